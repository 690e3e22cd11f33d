# Paper Fig. 5: right mode, robot starts at (2, 0), ahead of the person on its path.
name: straight_right
duration: 15.0
side: right
person: {model: straight, speed: 1.0, start: [1.0, 0.0, 0.0]}
robot: {start: [2.0, 0.0, 0.0]}
obstacles: []
