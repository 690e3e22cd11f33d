# accompany_ros sim parameters (ROS 2 params file): a base in real time on the wall clock,
# driven by any cmd_vel publisher, until stopped. Load with
#   ros2 run accompany_ros sim --ros-args --params-file config/sim.yaml
# For tests and benches add config/sim_lockstep.yaml (own /clock, lockstep, exit at the end).
sim:
  ros__parameters:
    scenario: figure8_obstacles  # shipped name or path to a scenario file
    source: vicon  # person pose source: amfitrack (base_link, ~60 Hz) | vicon (world, ~100 Hz)
    step_hz: 100.0  # Hz, sim step (= control rate in lockstep)
    lockstep: false  # advance only after the command for the step arrived
    publish_clock: false  # own /clock (then run the other nodes with use_sim_time)
    rate_factor: 1.0  # speed cap vs real time, 0 = as fast as lockstep allows
    exit_at_end: false  # keep running after the walk; the person stands still at its end
    loop: false  # walk the scenario again at its end
    person_waits: true  # the person starts walking with the first command
    cmd_vel_stamped: true  # TwistStamped, as Jazzy's diff_drive_controller; false for teleop's Twist
    dropout: 0.0  # probability a pose sample is lost
    burst_rate: 0.0  # 1/s, dropout bursts per second
    burst_duration: 3.0  # s
    latency: 0.0  # s, pose publication delay
    noise: 0.0  # m, extra Gaussian pose noise
    range_limit: 0.0  # m, beacon range, 0 = unlimited
    slip: 0.0  # fraction of wheel speed lost (the odometry does not see it: it drifts)
    odom_dead_after: -1.0  # s, odometry stops then, negative = never
    receiver_x: 0.0  # m, AmfiTrack receiver mounting on the base (forward)
    receiver_y: 0.0  # m, (left)
    receiver_yaw: 0.0  # rad
