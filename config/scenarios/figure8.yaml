# Figure-8 walk (two ellipse lobes, x in [1, 8] m, y in [-10, 0.5] m) at 1.0 m/s, robot
# starting 2 m to the person's left.
name: figure8
duration: 45.0
side: left
person: {model: figure8, speed: 1.0, laps: 1}
robot: {start_relative: [0.0, 2.0, 0.0]}
obstacles: []
