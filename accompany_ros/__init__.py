"""accompany_ros: side-by-side human accompanying for a differential-drive robot.

The modules in this package (except :mod:`accompany_ros.nodes`) are a plain numpy
library: they never import rclpy, so the control law, models and metrics run in-process,
in benchmarks and in offline evaluators exactly as they run on the robot.
"""

__version__ = "0.1.0"
