"""Parameter sets as frozen dataclasses, with units, ranges and descriptions in one place.

Every leaf field carries its unit, range and description in ``metadata``; the ROS nodes
declare their parameters from :func:`specs` (so descriptors, ranges and defaults have a
single home) and the in-process tools load the same ``config/*.yaml`` files through
:func:`load_params_file`. Nested dataclasses become dotted names (``admittance.k_xy``).

Defaults are the paper's Table 2 where the paper gives a value, except the admittance
coefficients, which are retuned (see :class:`AdmittanceParams`).
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar

from accompany_ros.core.errors import AccompanyError
from accompany_ros.core.files import InputFileError, load_yaml
from accompany_ros.core.force import force_magnitude
from accompany_ros.core.motion import WALKING
from accompany_ros.core.stability import stable_step


class ParameterError(AccompanyError):
    """A parameter value is missing, of the wrong type, out of range or inconsistent."""


def param(
    default: Any,
    desc: str,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    choices: tuple[str, ...] | None = None,
) -> Any:
    """A dataclass field with its description, unit and admissible range."""
    return dataclasses.field(
        default=default,
        metadata={"desc": desc, "unit": unit, "lo": lo, "hi": hi, "choices": choices},
    )


METHODS = ("admittance", "pid", "vsm")
#: every following method the controller runs: METHODS (the paper's comparison, Table 3)
#: and the sampling MPC (core/planner.py)
FOLLOW_METHODS = (*METHODS, "mpc")
AVOIDANCE = ("bd", "apf", "vsm", "bd2", "none")
SIDES = ("left", "right")


@dataclasses.dataclass(frozen=True)
class AdmittanceParams:
    """Admittance outer loop (eq 6-10) and interaction force (eq 7-8).

    x and y share one coefficient set (the world axes are arbitrary, so an isotropic
    admittance is the only frame-independent choice); th has its own. The force acts on
    x and y only.

    Retuned: Table 2's i = 0.01, b = 0.05, k = 0.20 (omega_n 4.47 rad/s, damping 0.56)
    makes the reference race toward X_d and overshoot (paper-notes section 10). We keep
    the paper's structure and its force (gamma = 3, n = 3) and choose a slower, critically
    damped filter: the trade is a smoother approach (lower V_RMS) for a longer
    convergence time. The paper's value is in each parameter's description; the reasons
    are in docs/design.md.
    """

    m_xy: float = param(1.0, "virtual mass i on x and y (retuned; paper 0.01)", "kg", 1e-4, 1e3)
    b_xy: float = param(2.0, "virtual damping b on x and y (retuned; paper 0.05)", "N s/m", 0.0, 1e4)
    k_xy: float = param(1.0, "virtual stiffness k on x and y (retuned; paper 0.20)", "N/m", 1e-4, 1e4)
    m_th: float = param(1.0, "virtual inertia i on th (retuned; paper 0.01)", "kg m^2", 1e-4, 1e3)
    b_th: float = param(3.0, "virtual damping b on th (retuned; paper 0.05)", "N m s/rad", 0.0, 1e4)
    k_th: float = param(2.25, "virtual stiffness k on th (retuned; paper 0.20)", "N m/rad", 1e-4, 1e4)
    gamma: float = param(3.0, "interaction force gain gamma (force at contact)", "N", 0.0, 100.0)
    n: float = param(3.0, "interaction force order n", "", 1.0, 10.0)


@dataclasses.dataclass(frozen=True)
class InnerLoopParams:
    """PD pose loop in the robot frame with heading compensation (eq 11-13), Table 2.

    K_dw = (2 zeta sqrt(K_pw v) - K_pth) / v: the cross-track damping zeta = 1/sqrt(2) at
    walking pace v = 1.2 m/s (the derivation is in core/inner_loop.py)."""

    kpv: float = param(5.0, "linear P gain K_pv (retuned; paper 15.1)", "1/s", 0.0, 100.0)
    kdv: float = param(0.5, "linear D gain K_dv (retuned; paper 10.0)", "", 0.0, 100.0)
    kpw: float = param(5.0, "angular P gain K_pw (retuned; paper 10.0)", "rad/(s m)", 0.0, 100.0)
    kdw: float = param(1.8, "angular D gain K_dw (cross-track damping 1/sqrt(2) at 1.2 m/s; paper 10.2)", "rad/m", 0.0, 100.0)
    kpth: float = param(1.3, "heading compensation gain K_pth", "1/s", 0.0, 100.0)
    psi: float = param(0.2, "heading compensation gate psi on |e_x| and |e_y|", "m", 0.0, 5.0)
    deriv_tau: float = param(0.05, "time constant of the derivative low-pass", "s", 0.0, 1.0)
    feedforward: bool = param(True, "add the reference's own velocity to the PD output")


#: smallest admissible acceleration limit (m/s^2 or rad/s^2): a limit of 0 freezes the command
MIN_ACCEL = 0.1


@dataclasses.dataclass(frozen=True)
class LimitParams:
    """Command limits for a 40 kg indoor base; ``accel_limit`` switches the acceleration limits off."""

    v_max: float = param(2.0, "maximum forward speed", "m/s", 0.0, 5.0)
    v_min: float = param(0.0, "minimum (reverse) speed; 0 = never reverse beside a person", "m/s", -5.0, 0.0)
    w_max: float = param(2.0, "maximum |angular speed|", "rad/s", 0.0, 10.0)
    # a_max and dw_max also bound how fast a command may fall: 0 would hold the last
    # command forever (the robot could never brake), so both must be > 0
    a_max: float = param(2.0, "maximum |linear acceleration| (limiter on)", "m/s^2", MIN_ACCEL, 50.0)
    dw_max: float = param(8.0, "maximum |angular acceleration| (limiter on)", "rad/s^2", MIN_ACCEL, 100.0)
    accel_limit: bool = param(True, "apply the acceleration limits to the command")


@dataclasses.dataclass(frozen=True)
class VSMFollowParams:
    """Virtual spring model following baseline (Yao et al., Robot 2021)."""

    k_s: float = param(1.5, "virtual spring stiffness", "N/m", 0.0, 1e3)
    c_s: float = param(1.0, "virtual damper", "N s/m", 1e-3, 1e3)
    k_th: float = param(3.0, "heading gain toward the spring direction", "1/s", 0.0, 100.0)


@dataclasses.dataclass(frozen=True)
class MPCParams:
    """Sampling MPC (core/planner.py): the ``mpc`` following method and the clairvoyant
    bound of ``accompany bench walks --bound``. Weights are per rollout step (``step``)."""

    horizon: float = param(2.5, "planning horizon", "s", 0.2, 10.0)
    step: float = param(0.1, "knot and rollout step of a plan", "s", 0.01, 1.0)
    replan: float = param(0.1, "replan period (the plan is held in between)", "s", 0.01, 1.0)
    samples: int = param(256, "command sequences sampled per iteration", "", 8, 4096)
    iterations: int = param(3, "cross-entropy iterations per replan", "", 1, 20)
    elites: int = param(12, "cheapest samples the next iteration's mean is taken from", "", 1, 1024)
    shrink: float = param(0.6, "factor on the sampling spread per iteration", "", 0.05, 1.0)
    sigma_v: float = param(1.0, "sampling spread of the speed over the horizon (random walk)", "m/s", 0.0, 10.0)
    sigma_w: float = param(1.5, "sampling spread of the turn rate over the horizon (random walk)", "rad/s", 0.0, 20.0)
    w_rho: float = param(1.0, "weight of (rho - rho_d)^2", "1/m^2", 0.0, 1e6)
    w_band: float = param(2000.0, "weight of the squared depth beyond the comfort band (less band_margin)", "1/m^2",
                          0.0, 1e9)
    band_margin: float = param(0.05, "the band's edges the cost keeps clear of, and the margin kept from intimate",
                               "m", 0.0, 0.3)
    w_enter: float = param(0.5, "cost per step before the robot has come within band_margin of the band", "",
                           0.0, 1e6)
    w_intimate: float = param(2000.0, "weight of the squared depth inside intimate_radius + band_margin", "1/m^2",
                              0.0, 1e9)
    w_alpha: float = param(0.5, "weight of 1 - cos(alpha - alpha_d), the side", "", 0.0, 1e6)
    w_beta: float = param(0.1, "weight of 1 - cos(beta), facing the person's way", "", 0.0, 1e6)
    w_dv: float = param(0.5, "weight of the squared speed command change per step", "s^2/m^2", 0.0, 1e6)
    w_dw: float = param(0.05, "weight of the squared turn command change per step", "s^2/rad^2", 0.0, 1e6)
    seed: int = param(0, "seed of the sampling (the same seed gives the same commands)", "", 0, 2**31 - 1)

    def check(self) -> None:
        if self.elites >= self.samples:
            raise ParameterError(f"mpc.elites ({self.elites}) must be below mpc.samples ({self.samples})")


@dataclasses.dataclass(frozen=True)
class BDParams:
    """Behavioural-dynamics avoidance (eq 14-16), Table 2 and the paper's simulation."""

    k0: float = param(60.0, "BD gain k0", "rad/s", 0.0, 1e3)
    c1: float = param(0.42, "BD bearing decay c1", "1/rad", 0.0, 100.0)
    c2: float = param(0.1, "BD distance decay c2", "1/m", 0.0, 100.0)
    d_s: float = param(1.5, "influence distance, edge to edge (retuned; paper 0.6)", "m", 0.0, 10.0)


@dataclasses.dataclass(frozen=True)
class APFParams:
    """Khatib artificial potential field avoidance baseline."""

    eta: float = param(0.4, "repulsive gain eta", "m^3/s", 0.0, 100.0)
    d0: float = param(1.5, "influence distance d0, edge to edge (as BD's d_s)", "m", 0.0, 10.0)
    k_v: float = param(1.0, "share of the repulsion on v (heading component)", "", 0.0, 100.0)
    k_w: float = param(4.0, "share of the repulsion on w (normal component)", "rad/m", 0.0, 100.0)
    committed_side: bool = param(False, "pass each obstacle on a side committed by BD's rule (push from its far edge,"
                                 " target shaped on that side)")


@dataclasses.dataclass(frozen=True)
class VSMAvoidParams:
    """Virtual springs normal to the obstacle edge (Yao et al., Robot 2021)."""

    k_spring: float = param(3.0, "spring stiffness", "1/s", 0.0, 100.0)
    d_s: float = param(1.5, "spring rest length, edge to edge (as BD's d_s)", "m", 0.0, 10.0)
    k_v: float = param(1.0, "share of the spring force on v", "", 0.0, 100.0)
    k_w: float = param(4.0, "share of the spring force on w", "rad/m", 0.0, 100.0)
    committed_side: bool = param(False, "pass each obstacle on a side committed by BD's rule (push from its far edge,"
                                 " target shaped on that side)")


@dataclasses.dataclass(frozen=True)
class FormationParams:
    """Beside / tandem and the side to walk on (core/formation.py)."""

    enabled: bool = param(True, "drop behind the person where the side-by-side slot is blocked")
    margin: float = param(0.1, "free space the slot needs beyond the robot footprint", "m", 0.0, 2.0)
    lookahead: float = param(3.5, "how far ahead the slot is checked on the predicted walk", "s", 0.0, 10.0)
    hold: float = param(1.0, "the slot must be free this long before the robot comes back beside", "s", 0.0, 30.0)
    side_after: float = param(3.0, "own slot blocked this long (other side free) -> change side", "s", 0.0, 600.0)
    tandem_distance: float = param(1.0, "distance behind the person along their trail in tandem", "m", 0.3, 5.0)
    shift_time: float = param(2.5, "time the target takes from beside to behind and back", "s", 0.0, 10.0)


@dataclasses.dataclass(frozen=True)
class GiveWayBystanderParams:
    """Giving way to a bystander on a collision course (core/give_way_bystander.py)."""

    enabled: bool = param(True, "step out of the way of a walker predicted to walk into the robot")
    horizon: float = param(2.5, "a walker counts when contact is predicted within this time", "s", 0.0, 10.0)
    margin: float = param(0.15, "free space kept from a walker's path beyond contact", "m", 0.0, 2.0)
    min_speed: float = param(WALKING, "slower movers are not walkers", "m/s", 0.0, 5.0)
    speed: float = param(1.0, "top speed of the step aside", "m/s", 0.0, 5.0)
    reverse_speed: float = param(1.0, "top reverse speed while giving way (0 = never reverse)", "m/s", 0.0, 5.0)
    hold: float = param(0.5, "keep giving way this long after the walker is no longer on a collision course", "s",
                        0.0, 10.0)


@dataclasses.dataclass(frozen=True)
class GiveWayCompanionParams:
    """Giving way to the companion, the accompanied person, when their own walk would run
    into the robot (core/give_way_companion.py)."""

    enabled: bool = param(True, "make way for the accompanied person when their own walk would run into the robot")
    horizon: float = param(1.2, "how far ahead the person's walk and the robot's command are followed", "s",
                           0.1, 5.0)
    margin: float = param(0.05, "act when the person would come within intimate_radius + this", "m", 0.0, 2.0)
    clear: float = param(0.15, "distance beyond intimate_radius + this counts for nothing more", "m", 0.0, 2.0)


@dataclasses.dataclass(frozen=True)
class RulesParams:
    """Switches of the rules beyond the paper that had none (core/behaviour.py declares
    every rule, its order and its switch); read-only at run time, like ``limits.*``."""

    resume_hysteresis: bool = param(True, "estimator: a standing track walks again only above 1.5 x the hold "
                                    "speed")
    steady_turn: bool = param(True, "estimator: a steady turn turns the path chord on by its least rate")
    adaptive_noise: bool = param(True, "estimator: assume twice the measured position noise where it is below "
                                 "meas_sigma")
    restart_until_velocity: bool = param(True, "restart the controller each step until a new track's velocity "
                                         "is measured")
    track_restart: bool = param(True, "restart the controller when the person track restarts elsewhere")
    side_turn_about: bool = param(True, "after the person turned about, take the side the robot is now on")
    side_crossing: bool = param(True, "never cross in front of a walking person to get back to the side")
    side_change_behind: bool = param(True, "a side asked for at run time is reached round the person's back "
                                     "(through tandem; needs formation.enabled)")
    relevant_obstacles: bool = param(True, "in tandem, steer round only what the person's trail from the robot "
                                     "touches")
    condense_points: bool = param(True, "of a wall's points, only the nearest and the nearest ahead push the "
                                  "avoidance term")
    confine: bool = param(True, "admittance: the reference never leads beyond the band's outer half")
    hold_standing: bool = param(True, "inner loop: beside a standing person, hold or go straight to the place")
    wait_for_reference: bool = param(True, "inner loop: ahead of a walking reference that comes up, wait facing "
                                     "the person's way")
    closing_cap: bool = param(True, "close on the tracked point no faster than the base can brake to its speed")
    arc_cap: bool = param(True, "a turn beyond w_max keeps its arc in the band's outer half")
    anticipate: bool = param(False, "replace the command where another keeps the band better over the "
                             "person's plausible futures")
    step_back: bool = param(True, "beside a person who steps back, step back with them")


@dataclasses.dataclass(frozen=True)
class ControllerConfig:
    """Everything the accompanying controller needs."""

    rate_hz: float = param(100.0, "control loop rate", "Hz", 1.0, 1000.0)
    side: str = param("left", "accompanying side", choices=SIDES)
    method: str = param("admittance", "following method", choices=FOLLOW_METHODS)
    avoidance: str = param("bd", "obstacle avoidance method", choices=AVOIDANCE)
    rho_d: float = param(1.0, "desired robot-person distance", "m", 0.5, 5.0)
    intimate_radius: float = param(0.45, "intimate zone radius (rho_d must exceed it)", "m", 0.0, 2.0)
    robot_radius: float = param(0.3, "robot footprint radius", "m", 0.0, 2.0)
    obstacle_radius: float = param(0.3, "radius of point obstacles (PoseArray)", "m", 0.0, 5.0)
    target_margin: float = param(
        0.25, "keep the desired pose this far beyond obstacle contact, for every avoidance method (0 = off)",
        "m", 0.0, 5.0)
    admittance: AdmittanceParams = dataclasses.field(default_factory=AdmittanceParams)
    inner: InnerLoopParams = dataclasses.field(default_factory=InnerLoopParams)
    limits: LimitParams = dataclasses.field(default_factory=LimitParams)
    vsm_follow: VSMFollowParams = dataclasses.field(default_factory=VSMFollowParams)
    bd: BDParams = dataclasses.field(default_factory=BDParams)
    apf: APFParams = dataclasses.field(default_factory=APFParams)
    vsm_avoid: VSMAvoidParams = dataclasses.field(default_factory=VSMAvoidParams)
    formation: FormationParams = dataclasses.field(default_factory=FormationParams)
    give_way_bystander: GiveWayBystanderParams = dataclasses.field(default_factory=GiveWayBystanderParams)
    give_way_companion: GiveWayCompanionParams = dataclasses.field(default_factory=GiveWayCompanionParams)
    rules: RulesParams = dataclasses.field(default_factory=RulesParams)
    mpc: MPCParams = dataclasses.field(default_factory=MPCParams)

    def check(self) -> None:
        """Consistency rules that involve more than one field."""
        if self.rho_d <= self.intimate_radius:
            raise ParameterError(
                f"rho_d ({self.rho_d} m) must be above the intimate zone ({self.intimate_radius} m)"
            )
        if self.limits.v_min > self.limits.v_max:
            raise ParameterError("limits.v_min must not exceed limits.v_max")
        floor = self.min_rate_hz()
        if self.rate_hz <= floor:
            raise ParameterError(f"rate_hz ({self.rate_hz} Hz) must be above {floor:.2f} Hz, where the admittance "
                                 "update (semi-implicit Euler) becomes unstable")

    def min_rate_hz(self) -> float:
        """The control rate below which the admittance filter's update diverges.

        :func:`accompany_ros.core.stability.stable_step` is the exact bound of the
        semi-implicit Euler update of m x'' + b x' + k x = F; inside rho_d the force adds
        its own stiffness (its steepest slope, sampled on rho in [0, rho_d]) to k on x and
        y. The floor is the inverse of the smaller of the x/y and th bounds. It is a
        stability floor, not a performance target: tracking gets worse well above it."""
        a, h = self.admittance, 1e-4
        rhos = [self.rho_d * i / 200.0 for i in range(200)]
        slope = max(abs(force_magnitude(r + h, self.rho_d, a.gamma, a.n) - force_magnitude(r, self.rho_d, a.gamma, a.n)) / h
                    for r in rhos)
        t_max = min(stable_step(a.m_xy, a.b_xy, a.k_xy + slope), stable_step(a.m_th, a.b_th, a.k_th))
        return 0.0 if math.isinf(t_max) else 1.0 / t_max


@dataclasses.dataclass(frozen=True)
class BaseParams:
    """Differential-drive base (Table 1) with the lag and limits of a real 40 kg base."""

    wheel_radius: float = param(0.07, "wheel radius r", "m", 0.01, 1.0)
    half_track: float = param(0.25, "half track d (axle centre to wheel)", "m", 0.01, 2.0)
    mass: float = param(40.0, "mass m", "kg", 0.1, 1000.0)
    inertia: float = param(0.08, "yaw inertia J (Table 1; looks small, kept as given)", "kg m^2", 1e-4, 1e3)
    wheel_speed_max: float = param(30.0, "wheel speed saturation", "rad/s", 0.1, 1000.0)
    lag_tau: float = param(0.1, "first-order velocity lag of the base", "s", 0.0, 5.0)
    a_max: float = param(2.0, "linear acceleration the motors can give", "m/s^2", 0.01, 100.0)
    dw_max: float = param(6.0, "angular acceleration the motors can give", "rad/s^2", 0.01, 1000.0)
    cmd_timeout: float = param(0.5, "brake when no command for this long (0 = off)", "s", 0.0, 10.0)


T = TypeVar("T")


@dataclasses.dataclass(frozen=True)
class Spec:
    """One leaf parameter: dotted name, default and admissible values."""

    name: str
    default: Any
    type: type
    desc: str
    unit: str
    lo: float | None
    hi: float | None
    choices: tuple[str, ...] | None


def specs(cls: type[Any], prefix: str = "") -> Iterator[Spec]:
    """All leaf parameters of a (nested) parameter dataclass, with dotted names."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        name = prefix + f.name
        ftype = hints[f.name]
        if dataclasses.is_dataclass(ftype):
            yield from specs(typing.cast(type, ftype), name + ".")
            continue
        md = f.metadata
        yield Spec(name, f.default, ftype, md["desc"], md["unit"], md["lo"], md["hi"], md["choices"])


def check_value(spec: Spec, value: Any) -> Any:
    """Coerce ``value`` to the spec's type and check its range; raise ParameterError."""
    if spec.type is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{spec.name}: expected true/false, got {value!r}")
        return value
    if spec.type is str:
        if not isinstance(value, str):
            raise ParameterError(f"{spec.name}: expected a string, got {value!r}")
        if spec.choices and value not in spec.choices:
            raise ParameterError(f"{spec.name}: {value!r} is not one of {', '.join(spec.choices)}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{spec.name}: expected a number, got {value!r}")
    if spec.type is int:
        if isinstance(value, float) and not value.is_integer():
            raise ParameterError(f"{spec.name}: expected an integer, got {value!r}")
        n = int(value)
        if (spec.lo is not None and n < spec.lo) or (spec.hi is not None and n > spec.hi):
            raise ParameterError(f"{spec.name}: {n} is outside [{spec.lo}, {spec.hi}]")
        return n
    x = float(value)
    if not math.isfinite(x):
        raise ParameterError(f"{spec.name}: must be finite, got {value!r}")
    if (spec.lo is not None and x < spec.lo) or (spec.hi is not None and x > spec.hi):
        raise ParameterError(f"{spec.name}: {x} {spec.unit} is outside [{spec.lo}, {spec.hi}]")
    return x


def build(cls: type[T], values: Mapping[str, Any], prefix: str = "") -> T:
    """Build a parameter dataclass from dotted names; unknown names are refused."""
    known = {s.name for s in specs(cls)}
    unknown = sorted(k for k in values if prefix + k not in known and k not in known)
    if prefix == "" and unknown:
        raise ParameterError(f"unknown parameter(s): {', '.join(unknown)}")
    return _build(cls, values, prefix)


def _build(cls: type[T], values: Mapping[str, Any], prefix: str) -> T:
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        ftype = hints[f.name]
        name = prefix + f.name
        if dataclasses.is_dataclass(ftype):
            kwargs[f.name] = _build(typing.cast(type, ftype), values, name + ".")
        elif name in values:
            spec = next(s for s in specs(cls, prefix) if s.name == name)
            kwargs[f.name] = check_value(spec, values[name])
    obj = cls(**kwargs)
    check = getattr(obj, "check", None)
    if callable(check):
        check()
    return obj


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested YAML mapping -> dotted names."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def read_ros_params(path: Path, node: str) -> dict[str, Any]:
    """The flattened ``ros__parameters`` of ``node`` (or ``/**``) in a ROS 2 params file."""
    try:
        doc = load_yaml(path, "parameter file")
    except InputFileError as err:
        raise ParameterError(str(err)) from None
    if not isinstance(doc, Mapping):
        raise ParameterError(f"{path}: not a ROS 2 parameter file")
    out: dict[str, Any] = {}
    for key in ("/**", node, "/" + node):
        section = doc.get(key)
        if isinstance(section, Mapping) and isinstance(section.get("ros__parameters"), Mapping):
            out.update(flatten(section["ros__parameters"]))
    return out


def load_params_file(cls: type[T], path: Path, node: str, prefix: str = "",
                     overrides: Mapping[str, Any] | None = None) -> T:
    """Build ``cls`` from a ROS 2 parameter file, ignoring names ``cls`` does not know
    (the same file also carries the node's topic and frame parameters). With ``prefix``
    only the names under it count, e.g. ``estimator.`` for :class:`EstimatorParams`.
    ``overrides`` (dotted names, as ``-p name:=value``) replace the file's values and are
    checked like them; an unknown one is refused."""
    known = {s.name for s in specs(cls)}
    flat = read_ros_params(path, node)
    values = {k[len(prefix):]: v for k, v in flat.items() if k.startswith(prefix) and k[len(prefix):] in known}
    return build(cls, {**values, **(overrides or {})})


def config_dir() -> Path:
    """The installed ``config/`` folder (share/accompany_ros/config or the source tree)."""
    here = Path(__file__).resolve().parent
    candidates = [here.parents[1] / "config"]  # the source tree: accompany_ros/core/ -> repo root
    candidates += [p / "share" / "accompany_ros" / "config" for p in here.parents]
    for c in candidates:
        if (c / "controller.yaml").is_file():
            return c
    raise ParameterError("cannot find the accompany_ros config/ folder")
