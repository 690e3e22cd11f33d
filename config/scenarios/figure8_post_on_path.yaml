# Figure-8 walk with a post exactly ON the robot's expected (left) path, 16 s into the
# walk: there is no room beside the person there, so the robot drops behind them
# (tandem), passes, and comes back beside (issue 14; T_uc - t_forced should be 0).
name: figure8_post_on_path
duration: 45.0
side: left
person: {model: figure8, speed: 1.0, laps: 1}
robot: {start_relative: [0.0, 1.0, 0.0]}
obstacles: [[6.71, -6.636, 0.3]]
