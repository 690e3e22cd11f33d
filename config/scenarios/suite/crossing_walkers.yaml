# Eight social-force walkers from both sides of a 20 m wide plaza, crossing the pair's
# path where the pair walks 7-15 s into the walk (they react to the person and robot).
name: crossing_walkers
duration: 25.0
side: left
seed: 3
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0]}
robot: {start: [0.0, 1.0, 0.0]}
pedestrians: [{model: social_force, n: 8, seed: 3, region: [7.0, -10.0, 15.0, 10.0]}]
