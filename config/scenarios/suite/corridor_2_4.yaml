# A 2.4 m corridor from x = 4 to 18 m, centred on the pair: room to walk side by side
# (0.7 m from each centre to its wall).
name: corridor_2_4
duration: 25.0
side: left
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0]}
robot: {start: [0.0, 1.0, 0.0]}
walls: [[4.0, 1.7, 18.0, 1.7], [4.0, -0.7, 18.0, -0.7]]
