# A 1.4 m corridor from x = 6 to 14 m centred on the person: no room beside them, the
# robot must follow in tandem and come back beside after it.
name: corridor_1_4
duration: 25.0
side: left
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0]}
robot: {start: [0.0, 1.0, 0.0]}
walls: [[6.0, 0.7, 14.0, 0.7], [6.0, -0.7, 14.0, -0.7]]
