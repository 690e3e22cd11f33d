# Avoidance gains from `accompany bench tune-avoidance --write` (bench/tune.py): for each of
# BD, APF and VSM the same random search, 8 candidates (the shipped gains first),
# each on the same 20 Table 4 placements of the training seed 0;
# the winner has the lowest P_fail there, then the fewest collisions, then the shortest median return.
# APF and VSM pass on a committed side (BD's rule). Tables on held-out seeds:
# `accompany bench table4 --tuned --seed 1234` (and 99). Usable as a controller overlay too.
controller:
  ros__parameters:
    bd:  # training P_fail 0.0% (candidate 0)
      k0: 60.0
      c1: 0.42
      c2: 0.1
      d_s: 1.5
    apf:  # training P_fail 0.0% (candidate 2)
      eta: 0.064
      d0: 1.049
      k_v: 1.458
      k_w: 0.5
      committed_side: true
    vsm_avoid:  # training P_fail 0.0% (candidate 7)
      k_spring: 0.643
      d_s: 0.933
      k_v: 0.309
      k_w: 0.603
      committed_side: true
