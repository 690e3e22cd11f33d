# A post exactly on the robot's path (1 m left of the person's line): pass it and come back.
name: post_on_path
duration: 25.0
side: left
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0]}
robot: {start: [0.0, 1.0, 0.0]}
obstacles: [[10.0, 1.0, 0.3]]
