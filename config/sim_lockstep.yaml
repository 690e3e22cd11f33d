# Overlay on the sim's parameters for tests, benches and `accompany demo`: the sim owns
# /clock, advances one step per command and exits at the end of the scenario. Run the
# controller with config/controller_sim_time.yaml and the recorder with
# config/record_sim_time.yaml beside it (use_sim_time).
#   sim --ros-args --params-file config/sim.yaml --params-file config/sim_lockstep.yaml
sim:
  ros__parameters:
    lockstep: true  # advance only after the command for the step arrived
    publish_clock: true  # own /clock and stamp with sim time
    rate_factor: 0.0  # as fast as lockstep allows
    exit_at_end: true  # exit when the scenario ends
