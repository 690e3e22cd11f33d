"""Console entry points of the nodes: a stop signal is quiet from the first line on.

The node modules import rclpy and numpy, which takes a second or more on a loaded
machine; a SIGINT in that window raised KeyboardInterrupt inside an import and printed a
traceback. Imported first, this module turns SIGINT/SIGTERM into a clean exit until
:func:`accompany_ros.nodes.common.run` takes them over (it also sends the final zero
command, which only a running node has to send).
"""

from __future__ import annotations

import signal
import types


def _stop_before_start(signum: int, frame: types.FrameType | None) -> None:
    raise SystemExit(0)  # nothing started yet: nothing to stop, nothing to report


for _sig in (signal.SIGINT, signal.SIGTERM):
    signal.signal(_sig, _stop_before_start)


def controller() -> int:
    from accompany_ros.nodes.controller_node import main

    return main()


def sim() -> int:
    from accompany_ros.nodes.sim_node import main

    return main()


def record() -> int:
    from accompany_ros.nodes.record_node import main

    return main()


def replay() -> int:
    from accompany_ros.nodes.replay_node import main

    return main()
