# Figure-8 walk with two posts beside the robot's expected (left) path, as in the paper's
# real-robot run (Fig. 9): each post stands 1.1 m out from the robot's path on the far side
# from the person (0.5 m of free space if the robot stayed on its path, inside BD's 1.5 m
# influence distance), at the robot's expected positions 14 s and 30 s into the walk.
# Posts exactly ON the path are Table 4's business (`accompany bench table4`).
name: figure8_obstacles
duration: 45.0
side: left
person: {model: figure8, speed: 1.0, laps: 1}
robot: {start_relative: [0.0, 1.0, 0.0]}
obstacles: [[5.9, -7.35, 0.3], [5.93, 2.45, 0.3]]
