# Overlay on config/record.yaml beside a sim that owns /clock (config/sim_lockstep.yaml):
# log times on the sim's clock.
record:
  ros__parameters:
    use_sim_time: true
