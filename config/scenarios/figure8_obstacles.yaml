# Figure-8 walk with posts on the robot's expected (left) path, as in the paper's Fig. 7.
name: figure8_obstacles
duration: 45.0
side: left
person: {model: figure8, speed: 1.0, laps: 1}
robot: {start_relative: [0.0, 1.0, 0.0]}
obstacles: [[2.6, -8.6, 0.3], [6.7, -1.0, 0.3]]
