"""The person's motion states: the one set of speed thresholds every module reads.

A person slower than STANDING stands (the inner loop holds beside them, the estimator
holds their walking direction, the formation's trail stops extending); one faster than
WALKING walks (their path is a line the robot must not cross in front of them, a mover
that fast is a walker to give way to, a track that fast counts as walking in the
benches). Between the two the state is held: hysteresis, so that a person shuffling at
0.25 m/s neither starts nor stops a manoeuvre at every sample.

Below them, how hard people change pace: the person model fitted over whole data files
(docs/person-model.md, its pooled column), which the anticipation's futures and the
safety limiter's way-out check assume.
"""

#: below this speed the person stands, m/s
STANDING = 0.2
#: above this speed the person walks, m/s
WALKING = 0.3

# --- the person model (docs/person-model.md, pooled column) -----------------------------
SPEED_UP = 0.42  # m/s^2, max_speed_up_accel
TOP_SPEED = 1.92  # m/s, max_walking_speed
STOP_DECEL = 0.65  # m/s^2, max_stop_decel
WALK_OFF_ACCEL = 0.94  # m/s^2, walk_off_accel
