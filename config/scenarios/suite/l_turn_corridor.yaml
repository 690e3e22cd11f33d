# A 2.4 m corridor with a left turn: 10 m along +x, then 9 m along +y; the robot walks
# on the inside of the turn.
name: l_turn_corridor
duration: 26.0
side: left
person: {model: path, speed: 1.0, points: [[0.0, 0.0], [10.0, 0.0], [10.0, 9.0]]}
robot: {start: [0.0, 1.0, 0.0]}
walls: [[2.0, 1.7, 8.3, 1.7], [8.3, 1.7, 8.3, 10.0], [2.0, -0.7, 10.7, -0.7], [10.7, -0.7, 10.7, 10.0]]
