# Overlay for a person pose from the AmfiTrack beacon (robot frame, ~60 Hz, noise that
# grows with range): a smoother person track than VICON needs. Load after controller.yaml:
#   ros2 run accompany_ros controller --ros-args --params-file config/controller.yaml \
#     --params-file config/amfitrack.yaml
# The fault sweep (accompany bench faults --source amfitrack) and the graph tests use it.
controller:
  ros__parameters:
    estimator:
      accel_sigma: 0.3  # m/s^2, white-acceleration noise of the walk model (default 1.5)
      turn_tau: 1.0  # s, time constant of the turn-rate low-pass (default 0.3)
