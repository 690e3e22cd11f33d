"""Helpers shared by the nodes: parameters from specs, the Jazzy main pattern, stamps, QoS."""

from __future__ import annotations

import signal
import sys
import types
from collections.abc import Callable, Iterable
from typing import Any

import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from accompany_ros.core.errors import AccompanyError
from accompany_ros.core.params import Spec, specs

#: commands and odometry: reliable, volatile, depth 10 (style.md)
RELIABLE_QOS = QoSProfile(
    history=QoSHistoryPolicy.KEEP_LAST, depth=10,
    reliability=QoSReliabilityPolicy.RELIABLE, durability=QoSDurabilityPolicy.VOLATILE,
)
#: spin_once timeout, so that signals are handled while the clock stands still (s)
SPIN_PERIOD = 0.1


class StartError(AccompanyError):
    """A user mistake found at start (bad parameter, missing file): one line, exit 2."""


def descriptor(spec: Spec, read_only: bool = False) -> ParameterDescriptor:
    unit = f" [{spec.unit}]" if spec.unit else ""
    d = ParameterDescriptor(description=spec.desc + unit, read_only=read_only)
    if spec.type is float and spec.lo is not None and spec.hi is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo), to_value=float(spec.hi), step=0.0)]
    if spec.choices:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    return d


def declare_specs(node: Node, cls: type[Any], prefix: str = "", read_only: bool = False) -> list[str]:
    """Declare one ROS parameter per leaf of a parameter dataclass; return the names.

    rclpy enforces ``floating_point_range`` at declaration, so an out-of-range value from
    a params file fails here; the error is turned into one line by :func:`run`.
    """
    names = []
    for spec in specs(cls):
        name = prefix + spec.name
        default = float(spec.default) if spec.type is float else spec.default
        try:
            node.declare_parameter(name, default, descriptor(spec, read_only))
        except InvalidParameterValueException as err:
            value = _override(node, name)
            raise StartError(f"parameter {name}: {value} {spec.unit} is outside [{spec.lo}, {spec.hi}]") from err
        except InvalidParameterTypeException as err:
            raise StartError(f"parameter {name}: expected {spec.type.__name__}, got {_override(node, name)!r}") from err
        names.append(name)
    return names


def _override(node: Node, name: str) -> Any:
    p = node._parameter_overrides.get(name)  # noqa: SLF001 - only to word the error
    return None if p is None else p.value


def values(node: Node, names: Iterable[str], prefix: str = "") -> dict[str, Any]:
    """Current values of declared parameters, keyed without ``prefix``."""
    out = {}
    for name in names:
        out[name[len(prefix):]] = node.get_parameter(name).value
    return out


def declare(node: Node, name: str, default: Any, desc: str, read_only: bool = True) -> Any:
    """Declare a structural parameter (topic, frame, file) and return its value."""
    try:
        return node.declare_parameter(name, default, ParameterDescriptor(description=desc, read_only=read_only)).value
    except (InvalidParameterTypeException, ParameterUninitializedException) as err:
        raise StartError(f"parameter {name}: expected {type(default).__name__}, got {_override(node, name)!r}") from err


def stamp_to_sec(stamp: Any) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def sec_to_stamp(t: float, msg_stamp: Any) -> Any:
    ns = int(round(t * 1e9))
    msg_stamp.sec, msg_stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    return msg_stamp


def _raise_interrupt(signum: int, frame: types.FrameType | None) -> None:
    raise KeyboardInterrupt


def run(prog: str, make_node: Callable[[], Node], loop: Callable[[Node, SingleThreadedExecutor], None] | None = None,
        on_exit: Callable[[Node], None] | None = None, args: list[str] | None = None) -> int:
    """The Jazzy main pattern with one-line errors.

    rclpy's own signal handlers shut the context down before we could publish a final
    zero command, so SIGINT/SIGTERM raise KeyboardInterrupt here instead and ``on_exit``
    runs while the node can still publish.
    """
    rclpy.init(args=args if args is not None else sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _raise_interrupt)
    node: Node | None = None
    code = 0
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        if loop is not None:
            loop(node, executor)
        else:
            while rclpy.ok():
                executor.spin_once(timeout_sec=SPIN_PERIOD)
    except AccompanyError as err:  # StartError, ParameterError, a bad scenario
        print(f"{prog}: {err}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if on_exit is not None:
                try:
                    on_exit(node)
                except Exception as err:  # noqa: BLE001 - shutdown must go on
                    print(f"{prog}: on shutdown: {err}", file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def message_class(msgtype: str) -> Any:
    """``pkg/msg/Name`` -> the rclpy message class, only for installed ROS interface packages
    (see :mod:`accompany_ros.nodes.interfaces`: a name from a bag or a peer never chooses the
    module that is imported)."""
    from accompany_ros.nodes import interfaces

    return interfaces.message_class(msgtype)
