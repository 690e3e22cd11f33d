# accompany_ros sim parameters (ROS 2 params file). Load with
#   ros2 run accompany_ros sim --ros-args --params-file config/sim.yaml
sim:
  ros__parameters:
    scenario: figure8_obstacles  # shipped name or path to a scenario file
    source: vicon  # person pose source: amfitrack (base_link, ~60 Hz) | vicon (world, ~100 Hz)
    step_hz: 100.0  # Hz, sim step (= control rate in lockstep)
    lockstep: true  # advance only after the command for the step arrived
    publish_clock: true  # own /clock (run nodes with use_sim_time)
    rate_factor: 0.0  # speed cap vs real time, 0 = as fast as lockstep allows
    dropout: 0.0  # probability a pose sample is lost
    burst_rate: 0.0  # 1/s, dropout bursts per second
    burst_duration: 3.0  # s
    latency: 0.0  # s, pose publication delay
    noise: 0.0  # m, extra Gaussian pose noise
    range_limit: 0.0  # m, beacon range, 0 = unlimited
    slip: 0.0  # fraction of wheel speed lost
    odom_dead_after: -1.0  # s, odometry stops then, negative = never
