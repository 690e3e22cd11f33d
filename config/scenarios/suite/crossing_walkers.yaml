# Six social-force walkers crossing the pair's path (they react to the person and robot).
name: crossing_walkers
duration: 25.0
side: left
seed: 3
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0]}
robot: {start: [0.0, 1.0, 0.0]}
pedestrians: [{model: social_force, n: 6, seed: 3, region: [6.0, -9.0, 14.0, 10.0]}]
