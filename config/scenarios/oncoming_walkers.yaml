# Held out from the suite (issue 14: a check that the give-way rule is not tuned on
# ucy_crowd): six social-force walkers in a 3 m wide strip along the pair's path, each
# walking through the strip's centre and on, so they come toward the pair and overtake
# it along its line; they react to the person and the robot.
name: oncoming_walkers
duration: 25.0
side: left
seed: 11
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0]}
robot: {start: [0.0, 1.0, 0.0]}
pedestrians: [{model: social_force, n: 6, seed: 11, region: [6.0, -1.5, 22.0, 1.5]}]
