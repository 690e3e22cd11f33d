# Overlay on config/controller.yaml beside a sim that owns /clock (config/sim_lockstep.yaml).
#   controller --ros-args --params-file config/controller.yaml --params-file config/controller_sim_time.yaml
controller:
  ros__parameters:
    use_sim_time: true  # the clock is the sim's /clock
    publish_idle: true  # a lockstep sim advances on each command: keep sending zeros while idle
