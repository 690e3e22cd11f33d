# Posts beside the path: 1.1 m outside the robot's path and one on the person's far side.
name: posts_beside_path
duration: 25.0
side: left
person: {model: straight, speed: 1.0, start: [0.0, 0.0, 0.0]}
robot: {start: [0.0, 1.0, 0.0]}
obstacles: [[7.0, 2.1, 0.3], [10.0, -1.1, 0.3], [14.0, 2.1, 0.3]]
