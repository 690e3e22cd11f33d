# accompany_ros controller parameters (ROS 2 params file; also read by the benches).
# Table 2 values unless marked 'retuned'; units after each value. Load with
#   ros2 run accompany_ros controller --ros-args --params-file config/controller.yaml
controller:
  ros__parameters:
    rate_hz: 100.0  # Hz, control loop rate
    side: left  # accompanying side
    method: admittance  # following method
    avoidance: bd  # obstacle avoidance method
    rho_d: 1.0  # m, desired robot-person distance
    intimate_radius: 0.45  # m, intimate zone radius (rho_d must exceed it)
    robot_radius: 0.3  # m, robot footprint radius
    obstacle_radius: 0.3  # m, radius of point obstacles (PoseArray)
    cmd_vel_stamped: true  # TwistStamped (Jazzy's diff_drive_controller); false for a base that takes Twist
    enabled: true  # false: publish nothing (teleop drives); also the ~/enable service (std_srvs/SetBool)
    publish_idle: false  # idle without a person: one zero, then silence (true only beside a lockstep sim)
    robot_pose_topic: ""  # motion-capture robot pose (PoseStamped, world frame) for the pose, "" = odometry
    receiver_frame: amfitrack_receiver  # AmfiTrack poses come in this frame or in base_link
    use_tf2: true  # where tf2_ros is importable, the tf tree's receiver mounting and world->odom replace frames.*
    frames:  # fixed transforms standing in for tf2 (parent -> child: the child's pose in the parent)
      receiver_x: 0.0  # m, AmfiTrack receiver on base_link, forward
      receiver_y: 0.0  # m, left
      receiver_yaw: 0.0  # rad
      odom_x: 0.0  # m, odom origin in the VICON world frame
      odom_y: 0.0  # m
      odom_yaw: 0.0  # rad
    target_margin: 0.25  # m, keep the desired pose this far beyond obstacle contact, for every avoidance method (0 = off)
    admittance:
      m_xy: 1.0  # kg, virtual mass i on x and y (retuned; paper 0.01)
      b_xy: 2.0  # N s/m, virtual damping b on x and y (retuned; paper 0.05)
      k_xy: 1.0  # N/m, virtual stiffness k on x and y (retuned; paper 0.20)
      m_th: 1.0  # kg m^2, virtual inertia i on th (retuned; paper 0.01)
      b_th: 3.0  # N m s/rad, virtual damping b on th (retuned; paper 0.05)
      k_th: 2.25  # N m/rad, virtual stiffness k on th (retuned; paper 0.20)
      gamma: 3.0  # N, interaction force gain gamma (force at contact)
      n: 3.0  # interaction force order n
    inner:
      kpv: 5.0  # 1/s, linear P gain K_pv (retuned; paper 15.1)
      kdv: 0.5  # linear D gain K_dv (retuned; paper 10.0)
      kpw: 5.0  # rad/(s m), angular P gain K_pw (retuned; paper 10.0)
      kdw: 1.8  # rad/m, angular D gain K_dw (cross-track damping 1/sqrt(2) at 1.2 m/s; paper 10.2)
      kpth: 1.3  # 1/s, heading compensation gain K_pth
      psi: 0.2  # m, heading compensation gate psi on |e_x| and |e_y|
      deriv_tau: 0.05  # s, time constant of the derivative low-pass
      feedforward: true  # add the reference's own velocity to the PD output
    limits:
      v_max: 2.0  # m/s, maximum forward speed
      v_min: 0.0  # m/s, minimum (reverse) speed; 0 = never reverse beside a person
      w_max: 2.0  # rad/s, maximum |angular speed|
      a_max: 2.0  # m/s^2, maximum |linear acceleration| (limiter on)
      dw_max: 8.0  # rad/s^2, maximum |angular acceleration| (limiter on)
      accel_limit: true  # apply the acceleration limits to the command
    vsm_follow:
      k_s: 1.5  # N/m, virtual spring stiffness
      c_s: 1.0  # N s/m, virtual damper
      k_th: 3.0  # 1/s, heading gain toward the spring direction
    bd:
      k0: 60.0  # rad/s, BD gain k0
      c1: 0.42  # 1/rad, BD bearing decay c1
      c2: 0.1  # 1/m, BD distance decay c2
      d_s: 1.5  # m, influence distance, edge to edge (retuned; paper 0.6)
    apf:
      eta: 0.4  # m^3/s, repulsive gain eta
      d0: 1.5  # m, influence distance d0, edge to edge (as BD's d_s)
      k_v: 1.0  # share of the repulsion on v (heading component)
      k_w: 4.0  # rad/m, share of the repulsion on w (normal component)
      committed_side: false  # pass each obstacle on a side committed by BD's rule (push from its far edge, target shaped on that side)
    vsm_avoid:
      k_spring: 3.0  # 1/s, spring stiffness
      d_s: 1.5  # m, spring rest length, edge to edge (as BD's d_s)
      k_v: 1.0  # share of the spring force on v
      k_w: 4.0  # rad/m, share of the spring force on w
      committed_side: false  # pass each obstacle on a side committed by BD's rule (push from its far edge, target shaped on that side)
    formation:  # beside / tandem and the side to walk on (accompany_ros/core/formation.py)
      enabled: true  # drop behind the person where the side-by-side slot is blocked
      margin: 0.1  # m, free space the slot needs beyond the robot footprint
      lookahead: 3.5  # s, how far ahead the slot is checked on the predicted walk
      hold: 1.0  # s, the slot must be free this long before the robot comes back beside
      side_after: 3.0  # s, own slot blocked this long (other side free) -> change side
      tandem_distance: 1.0  # m, distance behind the person along their trail in tandem
      shift_time: 2.5  # s, time the target takes from beside to behind and back
    give_way_bystander:  # stepping out of a bystander's way (accompany_ros/core/give_way_bystander.py)
      enabled: true  # step out of the way of a walker predicted to walk into the robot
      horizon: 2.5  # s, a walker counts when contact is predicted within this time
      margin: 0.15  # m, free space kept from a walker's path beyond contact
      min_speed: 0.3  # m/s, slower movers are not walkers
      speed: 1.0  # m/s, top speed of the step aside
      reverse_speed: 1.0  # m/s, top reverse speed while giving way (0 = never reverse)
      hold: 0.5  # s, keep giving way this long after the walker is no longer on a collision course
    give_way_companion:  # out of the accompanied person's own way (accompany_ros/core/give_way_companion.py)
      enabled: true  # make way for the accompanied person when their own walk would run into the robot
      horizon: 1.2  # s, how far ahead the person's walk and the robot's command are followed
      margin: 0.05  # m, act when the person would come within intimate_radius + this
      clear: 0.15  # m, distance beyond intimate_radius + this counts for nothing more
    estimator:  # the person tracker (accompany_ros/runtime/estimator.py); rule switches as accompany rules lists them
      accel_sigma: 1.5  # m/s^2, white-acceleration noise of the walk model
      meas_sigma: 0.03  # m, largest position noise the filters assume
      heading_speed: 0.2  # m/s, hold the walking direction below this speed (core/motion.py STANDING)
      turn_tau: 0.3  # s, time constant of the turn-rate low-pass
      max_speed: 3.0  # m/s, fastest a person moves (glitch gate)
      gate_margin: 0.3  # m, allowance for noise in the glitch gate
      reinit_after: 10.0  # consecutive rejections before restarting the track
      max_predict: 0.5  # s, longest extrapolation ahead of the last sample
      heading_sigmas: 3.0  # also hold the direction below this many velocity standard deviations
      stop_window: 2.0  # s, rule stop_direction: on stopping, hold the direction walked within this window (0 = off)
      turn_model_speed: 0.5  # m/s, rule turn_model: the coordinated-turn model above this speed (above max_speed = off)
      speed_sigma: 1.0  # m/s^2, white-noise acceleration along the walk in the turn model
      turn_sigma: 1.0  # rad/s^2, white-noise turn acceleration in the turn model
      direction_window: 0.8  # m, rule path_chord: the walking direction over this last stretch of path (0 = off)
      sway_stride: 1.4  # m, rule sway_notch: the gait's stride notched out of the turn rate (0 = off)
    rules:  # switches of the rules beyond the paper (accompany rules lists every rule, its order and switch); read-only at run time
      resume_hysteresis: true  # estimator: a standing track walks again only above 1.5 x the hold speed
      steady_turn: true  # estimator: a steady turn turns the path chord on by its least rate
      adaptive_noise: true  # estimator: assume twice the measured position noise where it is below meas_sigma
      restart_until_velocity: true  # restart the controller each step until a new track's velocity is measured
      track_restart: true  # restart the controller when the person track restarts elsewhere
      side_turn_about: true  # after the person turned about, take the side the robot is now on
      side_crossing: true  # never cross in front of a walking person to get back to the side
      side_change_behind: true  # a side asked for at run time is reached round the person's back (through tandem)
      relevant_obstacles: true  # in tandem, steer round only what the person's trail from the robot touches
      condense_points: true  # of a wall's points, only the nearest and the nearest ahead push the avoidance term
      confine: true  # admittance: the reference never leads beyond the band's outer half
      hold_standing: true  # inner loop: beside a standing person, hold or go straight to the place
      wait_for_reference: true  # inner loop: ahead of a walking reference that comes up, wait facing the person's way
      closing_cap: true  # close on the tracked point no faster than the base can brake to its speed
      arc_cap: true  # a turn beyond w_max keeps its arc in the band's outer half
      anticipate: false  # replace the command where another keeps the band better over the person's plausible futures
      step_back: true  # beside a person who steps back, step back with them
    mpc:  # the sampling MPC (accompany_ros/core/planner.py): method mpc, and bench walks --bound
      horizon: 2.5  # s, planning horizon
      step: 0.1  # s, knot and rollout step of a plan
      replan: 0.1  # s, replan period (the plan is held in between)
      samples: 256  # command sequences sampled per iteration
      iterations: 3  # cross-entropy iterations per replan
      elites: 12  # cheapest samples the next iteration's mean is taken from
      shrink: 0.6  # factor on the sampling spread per iteration
      sigma_v: 1.0  # m/s, sampling spread of the speed over the horizon (random walk)
      sigma_w: 1.5  # rad/s, sampling spread of the turn rate over the horizon (random walk)
      w_rho: 1.0  # 1/m^2, weight of (rho - rho_d)^2
      w_band: 2000.0  # 1/m^2, weight of the squared depth beyond the comfort band (less band_margin)
      band_margin: 0.05  # m, the band's edges the cost keeps clear of, and the margin kept from intimate
      w_enter: 0.5  # cost per step before the robot has come within band_margin of the band
      w_intimate: 2000.0  # 1/m^2, weight of the squared depth inside intimate_radius + band_margin
      w_alpha: 0.5  # weight of 1 - cos(alpha - alpha_d), the side
      w_beta: 0.1  # weight of 1 - cos(beta), facing the person's way
      w_dv: 0.5  # s^2/m^2, weight of the squared speed command change per step
      w_dw: 0.05  # s^2/rad^2, weight of the squared turn command change per step
      seed: 0  # seed of the sampling (the same seed gives the same commands)
    safety:  # the safety limiter after the control law (runtime/safety.py); safety.* and limits.* are read-only at run time
      enabled: true  # apply the clearance rule (the velocity and acceleration limits always apply)
      person_min: 0.45  # m, hard minimum robot-person distance, centre to centre
      obstacle_min: 0.05  # m, hard minimum obstacle clearance, edge to edge
      buffer: 0.05  # m, extra distance kept on top of both minima
      decel: 1.5  # m/s^2, deceleration the stop is planned with (capped by limits.a_max)
      reaction_time: 0.15  # s, delay before braking takes effect (control period + base lag)
      person_motion: true  # count a person walking toward the robot against the stopping budget
      resume_ramp: 2.0  # s, after a re-acquisition or re-enable the speed limits grow to full over this time (0 = off)
      emergency_decel: 1.0  # m/s^2, the stop path brakes at least this hard, whatever limits.a_max
      emergency_dw: 3.0  # rad/s^2, the stop path stops turning at least this hard, whatever limits.dw_max
      reverse_max: 1.0  # m/s, fastest reverse the limiter lets through (giving way, stepping back), clearance behind permitting; 0 = never
      way_out_horizon: 1.0  # s, rule way_out: the person does not cap a command that keeps more distance than the capped one over this look-ahead (0 = off)
    scan:  # LaserScan -> obstacles (accompany_ros/runtime/perception.py), with scan_topic set
      max_beams: 1440  # scans with more beams are decimated to this many (nearest return per block)
      cluster_gap: 0.15  # m, neighbouring returns farther apart start a new cluster
      disc_extent: 0.8  # m, clusters shorter than this are discs, longer ones point sets
      point_spacing: 0.2  # m, spacing of the points kept along a long cluster
      point_radius: 0.02  # m, radius of each kept point
      person_gate: 0.45  # m, returns within this distance of the person estimate are the person
      max_age: 0.5  # s, scan obstacles expire after this long
      track_gate: 0.6  # m, a cluster within this distance continues a track
      moving_speed: 0.3  # m/s, a track faster than this is a mover
      min_track_age: 0.3  # s, history a track needs before its velocity is used
      predict_horizon: 3.0  # s, movers are predicted up to this far ahead
