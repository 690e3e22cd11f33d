# Paper Fig. 5: person walks straight along +x from (1, 0) at 1.0 m/s; robot starts at
# (0, 2) heading +x, 2 m to the person's left.
name: straight_left
duration: 15.0
side: left
person: {model: straight, speed: 1.0, start: [1.0, 0.0, 0.0]}
robot: {start: [0.0, 2.0, 0.0]}
obstacles: []
