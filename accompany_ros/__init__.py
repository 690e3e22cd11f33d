"""accompany_ros: side-by-side human accompanying for a differential-drive robot.

Layers, each importing only those before it: ``core`` (the paper's control law,
baselines, metrics, parameters), ``runtime`` (person estimator, supervisor, safety
limiter and the sensing-to-command pipeline), ``sim`` (base, person and sensor models,
scenarios, the in-process runner), ``nodes`` (the ROS 2 adapters, the only users of
rclpy besides ``bench``), ``bench`` (tables, sweeps, the process graph); ``evaluate``
(rosbag2 evaluators) needs ``core`` only.
"""

__version__ = "0.1.0"

from accompany_ros.core._compiled import activate as _activate

#: whether the control step runs the mypyc-compiled modules (``accompany_ros.core._compiled``)
COMPILED = _activate()
#: how the benches name what ran
BUILD = "compiled" if COMPILED else "plain Python"
