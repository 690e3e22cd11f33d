"""The paper's metrics (eq 17-20) and a few more, on plain arrays.

Inputs are time-aligned samples: ``t`` (N,) in s, ``robot`` and ``person`` (N, 3) as
(x, y, th) with the person's walking direction, ``cmd`` (N, 2) as (v, w); the same
functions serve the in-process runner and the bag evaluators. The paper leaves the
definitions open; these are ours (docs/modules.md, metrics, has each in full):

* convergence (T_end, eq 18): the first time from which rho, alpha and beta stay within
  0.05 m, 0.10 rad and 0.15 rad of their targets for HOLD = 2 s (else the run's end);
* E_RMS (eq 17) over [T_end, end]; V_RMS (eq 18) of the command differences over
  [T_start, T_end], the first from ``u_prev`` (the runner passes the start at rest);
* T_uc (eq 19): time outside 0.6 m <= rho <= 1.2 m from the first entry into the band;
  t_forced the part of it a formation the place forced took;
* P_fail (eq 20): a collision, or no return to the side (RETURN_TOL held for 1 s)
  within RETURN_TIME = 5 s of the closest approach;
* walls count as obstacles, bystanders as discs of BYSTANDER_RADIUS.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core import segments
from accompany_ros.core.accompany import alpha_desired, zeta_arrays
from accompany_ros.core.avoidance import clearance
from accompany_ros.core.geometry import wrap_array

CONVERGED_TOL = (0.05, 0.10, 0.15)  # rho m, alpha rad, beta rad
HOLD = 2.0  # s
COMFORT_BAND = (0.6, 1.2)  # m
INTIMATE = 0.45  # m
PERSONAL = 1.2  # m
SOCIAL = 3.6  # m
RETURN_TIME = 5.0  # s
RETURN_TOL = (0.2, 0.35)  # rho m, alpha rad
RETURN_HOLD = 1.0  # s
STILL_SPEED = 0.02  # m/s, |v| below this counts as not moving
BYSTANDER_RADIUS = 0.25  # m, body of a person walking by

Array = NDArray[np.float64]


def errors(robot: Array, person: Array, side: str | Array, rho_d: float) -> Array:
    """(N, 3) zeta - zeta_d, angles wrapped; ``side`` is the accompanying side, or the
    per-sample alpha_d (N,) of a controller that changed sides."""
    z = zeta_arrays(robot, person)
    z[:, 0] -= rho_d
    z[:, 1] = wrap_array(z[:, 1] - (alpha_desired(side) if isinstance(side, str) else side))
    z[:, 2] = wrap_array(z[:, 2])
    return z


def _held(t: Array, ok: NDArray[np.bool_], hold: float) -> int | None:
    """Index of the first sample from which ``ok`` stays true for ``hold`` seconds."""
    start: int | None = None
    for i in range(len(t)):
        if ok[i]:
            if start is None:
                start = i
            if t[i] - t[start] >= hold:
                return start
        else:
            start = None
    return None


def convergence_index(t: Array, err: Array, tol: tuple[float, float, float] = CONVERGED_TOL,
                      hold: float = HOLD) -> int | None:
    ok = (np.abs(err[:, 0]) <= tol[0]) & (np.abs(err[:, 1]) <= tol[1]) & (np.abs(err[:, 2]) <= tol[2])
    return _held(t, ok, hold)


def sample_dt(t: Array) -> Array:
    """Duration each sample stands for (forward difference; the last repeats)."""
    if len(t) < 2:
        return np.zeros(len(t))
    d = np.diff(t)
    return np.append(d, d[-1])


def rms(x: Array) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


def t_uncomfortable(t: Array, rho: Array, band: tuple[float, float] = COMFORT_BAND,
                   only: NDArray[np.bool_] | None = None) -> float:
    """T_uc; with ``only``, just the out-of-band samples where ``only`` is true."""
    inside = (rho >= band[0]) & (rho <= band[1])
    first = np.flatnonzero(inside)
    if len(first) == 0:
        return float(t[-1] - t[0]) if len(t) else 0.0
    dt = sample_dt(t)
    out = ~inside
    out[: first[0]] = False
    if only is not None:
        out &= only
    return float(np.sum(dt[out]))


def static_clearance(robot_xy: Array, obstacles: Array, walls: Array | None, robot_radius: float) -> Array:
    """Edge-to-edge clearance of every robot position to the nearest post or wall."""
    clear = clearance(robot_xy, obstacles, robot_radius)
    if walls is not None and len(walls):
        clear = np.minimum(clear, segments.distance(robot_xy, walls) - robot_radius)
    return clear


def bystander_clearance(robot_xy: Array, bystanders: Array | None, robot_radius: float) -> Array:
    """Edge-to-edge clearance of every robot position to the nearest bystander present (inf if none)."""
    if bystanders is None or bystanders.shape[1] == 0:
        return np.full(len(robot_xy), np.inf)
    d = np.hypot(bystanders[:, :, 0] - robot_xy[:, None, 0], bystanders[:, :, 1] - robot_xy[:, None, 1])
    d = np.where(np.isfinite(d), d, np.inf)
    out: NDArray[np.float64] = np.min(d, axis=1) - BYSTANDER_RADIUS - robot_radius
    return out


@dataclasses.dataclass(frozen=True)
class Metrics:
    duration_s: float
    rate_hz: float
    converged: bool
    t_converge: float
    e_rms: dict[str, float]
    v_rms: dict[str, float]
    t_uc: float
    collisions: int
    min_person_distance: float
    min_obstacle_clearance: float
    path_length: float
    peak_accel: dict[str, float]
    proxemics: dict[str, float]
    time_still: float
    jerk_rms: float
    t_forced: float = 0.0
    min_bystander_distance: float = math.inf

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def count_contacts(t: Array, clear: Array) -> int:
    """Number of separate contact episodes (clearance < 0)."""
    hit = clear < 0.0
    return int(np.sum(hit[1:] & ~hit[:-1]) + (1 if len(hit) and hit[0] else 0))


def compute(t: Array, robot: Array, person: Array, cmd: Array, side: str | Array, rho_d: float,
            obstacles: Array | None = None, robot_radius: float = 0.3,
            u_prev: tuple[float, float] | None = None, walls: Array | None = None,
            bystanders: Array | None = None, forced: NDArray[np.bool_] | None = None) -> Metrics:
    """All metrics of one run."""
    if len(t) < 2:
        raise ValueError("need at least two samples")
    err = errors(robot, person, side, rho_d)
    rho = err[:, 0] + rho_d
    k = convergence_index(t, err)
    end = len(t) - 1 if k is None else k
    win = slice(k if k is not None else 0, None)
    head = cmd[: end + 1] if u_prev is None else np.vstack([u_prev, cmd[: end + 1]])
    dcmd = np.diff(head, axis=0)
    obs = np.zeros((0, 3)) if obstacles is None else obstacles
    clear = static_clearance(robot[:, :2], obs, walls, robot_radius)
    by_clear = bystander_clearance(robot[:, :2], bystanders, robot_radius)
    dt = sample_dt(t)
    tt = np.diff(t)
    tt = np.where(tt > 0, tt, np.nan)
    acc = np.diff(cmd, axis=0) / tt[:, None]
    jerk = np.diff(acc[:, 0]) / tt[1:] if len(acc) > 1 else np.zeros(0)
    duration = float(t[-1] - t[0])
    prox = {
        "intimate": float(np.sum(dt[rho < INTIMATE])) / duration,
        "personal": float(np.sum(dt[(rho >= INTIMATE) & (rho < PERSONAL)])) / duration,
        "social": float(np.sum(dt[(rho >= PERSONAL) & (rho < SOCIAL)])) / duration,
        "public": float(np.sum(dt[rho >= SOCIAL])) / duration,
    }
    return Metrics(
        duration_s=duration,
        rate_hz=float((len(t) - 1) / duration) if duration > 0 else float("nan"),
        converged=k is not None,
        t_converge=float(t[end] - t[0]),
        e_rms={"rho": rms(err[win, 0]), "alpha": rms(err[win, 1]), "beta": rms(err[win, 2])},
        v_rms={"v": rms(dcmd[:, 0]), "w": rms(dcmd[:, 1])},
        t_uc=t_uncomfortable(t, rho),
        collisions=count_contacts(t, np.minimum(clear, by_clear)),
        min_person_distance=float(np.min(rho)),
        min_obstacle_clearance=float(np.min(clear)) if len(obs) or (walls is not None and len(walls)) else float("inf"),
        path_length=float(np.sum(np.hypot(np.diff(robot[:, 0]), np.diff(robot[:, 1])))),
        peak_accel={"v": float(np.nanmax(np.abs(acc[:, 0]))), "w": float(np.nanmax(np.abs(acc[:, 1])))},
        proxemics=prox,
        time_still=float(np.sum(dt[np.abs(cmd[:, 0]) < STILL_SPEED])),
        jerk_rms=rms(jerk[np.isfinite(jerk)]),
        t_forced=0.0 if forced is None else t_uncomfortable(t, rho, only=np.asarray(forced, dtype=bool)),
        min_bystander_distance=float(np.min(by_clear)),
    )


def command_metrics(t: Array, cmd: Array) -> dict[str, Any]:
    """V_RMS, peak acceleration and jerk of a command stream alone (no poses)."""
    tt = np.diff(t)
    tt = np.where(tt > 0, tt, np.nan)
    acc = np.diff(cmd, axis=0) / tt[:, None]
    d = np.diff(cmd, axis=0)
    return {
        "duration_s": float(t[-1] - t[0]),
        "rate_hz": float((len(t) - 1) / (t[-1] - t[0])) if t[-1] > t[0] else float("nan"),
        "v_rms": {"v": rms(d[:, 0]), "w": rms(d[:, 1])},
        "peak_accel": {"v": float(np.nanmax(np.abs(acc[:, 0]))), "w": float(np.nanmax(np.abs(acc[:, 1])))},
    }


@dataclasses.dataclass(frozen=True)
class TrialVerdict:
    failed: bool
    collision: bool
    returned: bool
    min_clearance: float
    t_closest: float
    t_return: float  # s from the closest approach to the start of the held return, nan if never


def trial_verdict(t: Array, robot: Array, person: Array, side: str | Array, rho_d: float,
                  obstacles: Array, robot_radius: float) -> TrialVerdict:
    """P_fail's per-trial rule (see module docstring)."""
    clear = clearance(robot[:, :2], obstacles, robot_radius)
    i = int(np.argmin(clear))
    collision = bool(clear[i] < 0.0)
    err = errors(robot, person, side, rho_d)
    ok = (np.abs(err[:, 0]) <= RETURN_TOL[0]) & (np.abs(err[:, 1]) <= RETURN_TOL[1])
    idx = np.flatnonzero(t >= t[i])
    k = _held(t[idx], ok[idx], RETURN_HOLD) if len(idx) else None
    t_return = float(t[idx][k] - t[i]) if k is not None else math.nan
    returned = t_return <= RETURN_TIME  # False for nan
    return TrialVerdict(collision or not returned, collision, returned, float(clear[i]), float(t[i] - t[0]), t_return)


def p_fail(verdicts: list[TrialVerdict]) -> float:
    return sum(v.failed for v in verdicts) / len(verdicts) if verdicts else math.nan
