"""accompany_ros: side-by-side human accompanying for a differential-drive robot.

Layers, each importing only those before it: ``core`` (the paper's control law,
baselines, metrics, parameters and their loading), then two that do not import each
other: ``sim`` (the world: base, person and pedestrian models, places, scenarios, the
pose sensor) and ``runtime`` (person estimator, supervisor, safety limiter and the
sensing-to-command pipeline); ``harness`` (the closed loop in process: the world through
the runtime, Table 4's trials, the physical bound); ``nodes`` (the ROS 2 adapters, the
only users of rclpy besides ``bench``); ``bench`` (tables, sweeps, the process graph);
``evaluate`` (rosbag2 evaluators) needs ``core`` only. No file-level import cycles
(test/test_layers.py).
"""

__version__ = "0.1.0"

from accompany_ros.core._compiled import activate as _activate

#: whether the control step runs the mypyc-compiled modules (``accompany_ros.core._compiled``)
COMPILED = _activate()
#: how the benches name what ran
BUILD = "compiled" if COMPILED else "plain Python"
