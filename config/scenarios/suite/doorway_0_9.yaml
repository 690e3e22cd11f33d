# A wall across the walk at x = 10 m with a 0.9 m doorway on the person's line.
name: doorway_0_9
duration: 25.0
side: left
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0]}
robot: {start: [0.0, 1.0, 0.0]}
walls: [[10.0, 0.45, 10.0, 6.0], [10.0, -0.45, 10.0, -6.0]]
