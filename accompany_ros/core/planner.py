"""A sampling MPC over (v, w) command sequences for side-by-side accompanying.

The planner knows the robot's command limits and a model of the base (wheel saturation,
first-order lag, motor acceleration limits) and is given the person's poses over its
horizon. Who gives them decides what it is: the *bound* (harness/bound.py) gives the true
future, a clairvoyant planner, the reference the following methods are measured
against; the ``mpc`` following method (:class:`MPCFollower`) predicts it from the
present at constant speed and turn rate.

Optimiser: iterated cross-entropy over knot commands every ``step`` seconds, all samples
rolled out at once with numpy, warm-started from the previous plan (always among the
samples), and projected onto the limits inside the rollout, so every plan is feasible.
The cost per step charges what T_uc counts (the depth beyond the comfort band once the
robot has entered it, ``w_enter`` per step before, the depth inside the intimate zone)
and, among plans that keep the band, prefers the desired place and smooth commands.
docs/modules.md (planner) has every term. Plain numpy, no ROS; deterministic for a
given ``MPCParams.seed`` and call sequence.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.accompany import alpha_desired, walk_samples
from accompany_ros.core.metrics import COMFORT_BAND
from accompany_ros.core.params import BaseParams, ControllerConfig, LimitParams, MPCParams
from accompany_ros.core.types import PersonState, Pose

Array = NDArray[np.float64]
#: the person's poses (K, 3) as (x, y, th) at the given absolute times (K,), the first now
Future = Callable[[Array], Array]


@dataclasses.dataclass(frozen=True)
class RobotState:
    """What a rollout starts from: the pose, the base's velocity, and the command in force
    (the limiter's last output, from which the next command's slew is limited)."""

    pose: Pose
    v: float
    w: float
    u_prev: tuple[float, float]


class Planner:
    """The sampling MPC (see the module docstring); :meth:`command` is the receding-horizon
    loop (replan every ``replan`` s, hold the plan in between), :meth:`plan` one replan."""

    def __init__(self, params: MPCParams, limits: LimitParams, base: BaseParams, rho_d: float,
                 intimate: float, side: str) -> None:
        self.p, self.limits, self.base = params, limits, base
        self.rho_d, self.intimate = rho_d, intimate
        self.side = side
        self.k = max(int(round(params.horizon / params.step)), 1)
        self.rng = np.random.default_rng(params.seed)
        self.t_plan = -math.inf  # when the plan held was made
        self.plan_u = np.zeros((self.k, 2))  # the plan held: (v, w) per knot from t_plan
        self.entered = False  # the robot has been in the comfort band (seen at a replan)

    def reset(self) -> None:
        self.t_plan = -math.inf
        self.plan_u = np.zeros((self.k, 2))
        self.entered = False
        self.rng = np.random.default_rng(self.p.seed)

    def command(self, t: float, state: RobotState, future: Future) -> tuple[float, float]:
        """The command at ``t``: a new plan when one is due (every ``replan`` s), else the
        knot of the plan held that covers ``t``."""
        if t - self.t_plan >= self.p.replan - 1e-9:
            person = future((t + self.p.step * np.arange(self.k + 1)).astype(np.float64))
            rho = math.hypot(state.pose.x - person[0, 0], state.pose.y - person[0, 1])
            self.entered = self.entered or bool(self.near_band(np.array([rho]))[0])
            self.plan_u = self.plan(state, person[1:], self._shifted(t), self.entered)
            self.t_plan = t
        i = min(int((t - self.t_plan) / self.p.step + 1e-9), self.k - 1)
        return float(self.plan_u[i, 0]), float(self.plan_u[i, 1])

    def near_band(self, rho: Array) -> NDArray[np.bool_]:
        """Counts as in the band for the band term: within ``band_margin`` of it. The
        real run is checked every control step, a rollout every ``step``: a plan that
        waited just outside the band (beside a fast walker, not yet at their speed)
        grazed it between rollout steps, and T_uc counted from there."""
        m = self.p.band_margin
        return (rho >= COMFORT_BAND[0] - m) & (rho <= COMFORT_BAND[1] + m)

    def _shifted(self, t: float) -> Array | None:
        """The plan held, moved on to start at ``t`` (its last knot repeated): the warm start."""
        if not math.isfinite(self.t_plan):
            return None
        skip = int(round((t - self.t_plan) / self.p.step))
        if skip >= self.k:
            return None
        return np.vstack([self.plan_u[skip:], np.repeat(self.plan_u[-1:], skip, axis=0)])

    def plan(self, state: RobotState, person: Array, warm: Array | None = None, entered: bool = True) -> Array:
        """One replan: the cheapest feasible (K, 2) knot sequence found, for the person's
        poses ``person`` (K, 3) at the end of each step; ``entered``: the robot has
        been in the band already (the band term counts from then on)."""
        p, k = self.p, self.k
        n = p.samples
        mean = np.tile(np.array(state.u_prev, dtype=float), (k, 1)) if warm is None else warm.copy()
        sigma = np.array([p.sigma_v, p.sigma_w]) / math.sqrt(k)  # per-step increments of the random walk
        best_u, best_c = mean, math.inf
        for _ in range(p.iterations):
            noise = np.cumsum(self.rng.standard_normal((n, k, 2)) * sigma, axis=1)
            u = mean[None] + noise
            u[0] = mean  # the mean itself (the warm start on the first iteration)
            u[1] = state.u_prev  # hold the command in force
            cost, u = self._rollout(state, person, u, entered)
            i = int(np.argmin(cost))
            if cost[i] < best_c:
                best_c, best_u = float(cost[i]), u[i].copy()
            elite = np.argpartition(cost, p.elites)[: p.elites]
            mean = u[elite].mean(axis=0)
            sigma = sigma * p.shrink
        return best_u

    def _rollout(self, state: RobotState, person: Array, u: Array, entered: bool) -> tuple[Array, Array]:
        """Costs (N,) of the knot sequences ``u`` (N, K, 2) and the sequences as the
        limits let them through (the velocity box, then the slew per step)."""
        p, lim, base = self.p, self.limits, self.base
        h = p.step
        n = u.shape[0]
        x = np.full(n, state.pose.x)
        y = np.full(n, state.pose.y)
        th = np.full(n, state.pose.th)
        vb = np.full(n, state.v)
        wb = np.full(n, state.w)
        pv = np.full(n, state.u_prev[0])
        pw = np.full(n, state.u_prev[1])
        lag = 1.0 if base.lag_tau <= 0.0 else 1.0 - math.exp(-h / base.lag_tau)
        dv_max, dw_max = lim.a_max * h, lim.dw_max * h
        av, aw = base.a_max * h, base.dw_max * h
        wheel = base.wheel_speed_max * base.wheel_radius  # fastest wheel rim speed, m/s
        lo, hi = COMFORT_BAND[0] + p.band_margin, COMFORT_BAND[1] - p.band_margin
        close = self.intimate + p.band_margin
        ad = alpha_desired(self.side)
        slot = person[:, 2] + ad
        cs, sn = np.cos(slot), np.sin(slot)
        pc, ps = np.cos(person[:, 2]), np.sin(person[:, 2])
        cost = np.zeros(n)
        been = np.full(n, entered)
        out = np.empty_like(u)
        for j in range(self.k):
            v = np.clip(np.clip(u[:, j, 0], lim.v_min, lim.v_max), pv - dv_max, pv + dv_max)
            w = np.clip(np.clip(u[:, j, 1], -lim.w_max, lim.w_max), pw - dw_max, pw + dw_max)
            cost += p.w_dv * (v - pv) ** 2 + p.w_dw * (w - pw) ** 2
            out[:, j, 0], out[:, j, 1] = v, w
            pv, pw = v, w
            # the base: wheel saturation (curvature kept), lag, motor acceleration limits
            scale = np.minimum(1.0, wheel / np.maximum(np.abs(v) + base.half_track * np.abs(w), 1e-9))
            vb = vb + np.clip(lag * (v * scale - vb), -av, av)
            wb = wb + np.clip(lag * (w * scale - wb), -aw, aw)
            mid = th + 0.5 * wb * h
            x = x + vb * h * np.cos(mid)
            y = y + vb * h * np.sin(mid)
            th = th + wb * h
            dx, dy = x - person[j, 0], y - person[j, 1]
            rho = np.sqrt(dx * dx + dy * dy)
            cost += p.w_rho * (rho - self.rho_d) ** 2
            been |= self.near_band(rho)
            cost += p.w_band * been * (np.maximum(lo - rho, 0.0) ** 2 + np.maximum(rho - hi, 0.0) ** 2)
            cost += p.w_enter * ~been  # a run that never enters counts as out of the band throughout
            cost += p.w_intimate * np.maximum(close - rho, 0.0) ** 2
            cost += p.w_alpha * (1.0 - (dx * cs[j] + dy * sn[j]) / np.maximum(rho, 1e-6))
            cost += p.w_beta * (1.0 - (np.cos(th) * pc[j] + np.sin(th) * ps[j]))
        return cost, out


def constant_turn_future(person: PersonState, params: MPCParams) -> Future:
    """The person's future as :class:`MPCFollower` sees it: walking on from ``person`` at
    its speed and turn rate (:func:`walk_samples`) at the planner's steps from now, now
    first (computed only when a replan asks)."""

    def future(times: Array) -> Array:
        k = len(times) - 1
        return np.array(walk_samples(person, k * params.step, params.step)[: k + 1])

    return future


class MPCFollower:
    """The ``mpc`` following method: the planner with the person's future predicted from
    the present (:func:`constant_turn_future`), replanned every ``mpc.replan`` s and held
    in between; the controller's step calls it at its own rate."""

    def __init__(self, cfg: ControllerConfig, base: BaseParams | None = None) -> None:
        self.cfg = cfg
        self.planner = Planner(cfg.mpc, cfg.limits, base or BaseParams(), cfg.rho_d, cfg.intimate_radius, cfg.side)

    def __call__(self, t: float, robot: Pose, robot_vel: tuple[float, float], u_prev: tuple[float, float],
                 person: PersonState, side: str, first: bool) -> tuple[float, float]:
        """The command at ``t``; ``first`` starts over (the controller's first step or a
        reset); a change of ``side`` replans at once."""
        pl = self.planner
        if first or side != pl.side:
            pl.side = side
            pl.reset()
        state = RobotState(robot, robot_vel[0], robot_vel[1], u_prev)
        return pl.command(t, state, constant_turn_future(person, self.cfg.mpc))
