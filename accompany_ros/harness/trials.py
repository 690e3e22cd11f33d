"""Many one-obstacle trials of one walk, each simulated only where its obstacle matters.

Table 4 runs the same figure-8 thousands of times, each with one post on the path. Until
the post comes within reach of anything in the controller, a trial is step for step the
walk without it; once the robot is past it, back beside the person and out of its reach
for the rest of the walk, the verdict (:func:`~accompany_ros.core.metrics.trial_verdict`)
cannot change. :class:`ObstacleTrials` therefore runs the obstacle-free walk once, keeps
a snapshot of the controller and the base every SNAPSHOT_EVERY steps, and simulates each
trial from the last snapshot before its post comes within reach (of the formation's slot
check, the avoidance's influence or the target shaping, each grown by MARGIN) until its
verdict is settled. The verdicts equal those of full runs, field for field
(test/test_trials.py); docs/modules.md (Table 4's trials) defines "within reach" and
"settled".
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.avoidance import clearance
from accompany_ros.core.formation import blocked
from accompany_ros.core.metrics import RETURN_HOLD, TrialVerdict, trial_verdict
from accompany_ros.core.params import ControllerConfig
from accompany_ros.harness.runner import InProcessRun
from accompany_ros.sim.scenario import Scenario

#: steps between snapshots of the obstacle-free walk
SNAPSHOT_EVERY = 25
#: m, extra distance on every reach test
MARGIN = 0.1
#: m, how much farther the trial's robot may drift from the obstacle-free one after the settling step
DEVIATION = 0.3
#: steps between the settling checks
CHECK_EVERY = 25


@dataclasses.dataclass(frozen=True)
class _Reach:
    """Per step of the obstacle-free walk: the reach discs and the robot's position."""

    walk: NDArray[np.float64]  # (N, 3) formation walk disc x, y, radius
    here: NDArray[np.float64]  # (N, 3) formation disc round the person, radius without the robot term
    robot_dist: NDArray[np.float64]  # (N,) robot-person distance
    person: NDArray[np.float64]  # (N, 2)
    robot: NDArray[np.float64]  # (N, 2)
    starts: NDArray[np.float64]  # (N, M, 2) the slot check's segments, both sides, padded to M rows
    ends: NDArray[np.float64]  # (N, M, 2)
    robot_row: NDArray[np.bool_]  # (N, M) rows that start at the robot


def _padded(segs: list[tuple[NDArray[np.float64], NDArray[np.float64], int]]
            ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """The slot check's per-step segments in (N, M, 2) arrays, each side's rows padded
    with copies of its robot row (a repeated segment changes no "any")."""
    m = max(n for _, _, n in segs)
    starts = np.empty((len(segs), 2 * m, 2))
    ends = np.empty_like(starts)
    robot = np.zeros((len(segs), 2 * m), dtype=bool)
    for k, (st, en, n) in enumerate(segs):
        for side in (0, 1):
            idx = [side * n + min(j, n - 1) for j in range(m)]
            starts[k, side * m:(side + 1) * m] = st[idx]
            ends[k, side * m:(side + 1) * m] = en[idx]
            robot[k, side * m + n - 1:(side + 1) * m] = True
    return starts, ends, robot


class ObstacleTrials:
    """The trials of ``scenario`` (without obstacles of its own) with one obstacle each."""

    def __init__(self, scenario: Scenario, cfg: ControllerConfig, accel_limit: bool | None = None) -> None:
        if len(scenario.obstacles) or len(scenario.walls) or scenario.pedestrians or scenario.sensing.obstacles != "centres":
            raise ValueError("ObstacleTrials needs a scenario without obstacles, walls or bystanders, sensing centres")
        self.scenario, self.cfg, self.accel_limit = scenario, cfg, accel_limit
        sim = InProcessRun(scenario, cfg, accel_limit=accel_limit)
        self.n, self.dt, self.person_model = sim.n, sim.dt, sim.person_model
        self.snapshots: dict[int, tuple[object, object]] = {}
        rows, walk, here, dist, segs = [], [], [], [], []
        formation = sim.ctrl.formation
        for i in range(sim.n):
            if i % SNAPSHOT_EVERY == 0:
                self.snapshots[i] = copy.deepcopy((sim.ctrl, sim.robot))
            person, pose = sim.person_model.state(i * sim.dt), sim.robot.pose
            w, h = formation.reach(person, pose)
            walk.append(w)
            here.append(h)
            dist.append(math.hypot(pose.x - person.x, pose.y - person.y))
            segs.append(formation.slot_segments(person, pose))
            rows.append(sim.step(i))
        self.log = np.array(rows, dtype=float)
        hr = np.array(here)
        hr[:, 2] -= np.maximum(np.array(dist), sim.cfg.rho_d)  # the robot term, added back per test
        self.reach = _Reach(np.array(walk), hr, np.array(dist), self.log[:, 4:6], self.log[:, 1:3], *_padded(segs))
        c = sim.cfg
        self.slot_clearance = c.robot_radius + c.formation.margin + MARGIN
        self.influence = max(c.bd.d_s, c.apf.d0, c.vsm_avoid.d_s) + c.robot_radius + MARGIN
        self.target_reach = max(c.rho_d, c.formation.tandem_distance) + c.robot_radius + c.target_margin + MARGIN

    def _within(self, o: NDArray[np.float64], slack: float, start: int = 0) -> NDArray[np.bool_]:
        """Per step of the obstacle-free walk from ``start`` on: whether the obstacle ``o`` (x, y, r) can
        change anything, with the robot up to ``slack`` farther off than the obstacle-free
        one: it blocks a segment of the formation's slot check (tested where it reaches
        the check's discs, an exact pre-filter), or is within the avoidance influence of
        the robot, or within reach of the desired pose."""
        x, y, r = (float(v) for v in o)
        rc = _Reach(*(getattr(self.reach, f.name)[start:] for f in dataclasses.fields(_Reach)))
        walk = np.hypot(rc.walk[:, 0] - x, rc.walk[:, 1] - y) - r < rc.walk[:, 2] + MARGIN
        here_r = rc.here[:, 2] + np.maximum(rc.robot_dist + slack, self.cfg.rho_d) + MARGIN
        d_person = np.hypot(rc.person[:, 0] - x, rc.person[:, 1] - y) - r
        out = (np.hypot(rc.robot[:, 0] - x, rc.robot[:, 1] - y) - r - slack < self.influence) | \
            (d_person < self.target_reach)
        cand = np.flatnonzero((walk | (d_person < here_r)) & ~out)
        if len(cand):
            st, en, rob = rc.starts[cand], rc.ends[cand], rc.robot_row[cand]
            hit = np.zeros(rob.shape, dtype=bool)
            for rows, clr in ((~rob, self.slot_clearance), (rob, self.slot_clearance + slack)):
                hit[rows] = blocked(st[rows], en[rows], o[None, :], clr)
            out[cand] = hit.any(axis=1)
        return out

    def verdict(self, obstacle: tuple[float, float, float]) -> TrialVerdict:
        """The verdict of the trial with ``obstacle`` (x, y, r), as
        :func:`~accompany_ros.core.metrics.trial_verdict` gives it on the full run."""
        obs = np.array([obstacle], dtype=float)
        near = np.flatnonzero(self._within(obs[0], 0.0))
        first = int(near[0]) if len(near) else self.n
        start = (min(first, self.n - 1) // SNAPSHOT_EVERY) * SNAPSHOT_EVERY
        sim = InProcessRun(self.scenario.with_obstacles(obs), self.cfg, accel_limit=self.accel_limit,
                           person_model=self.person_model)
        sim.ctrl, sim.robot = copy.deepcopy(self.snapshots[start])  # type: ignore[assignment]
        log = np.empty_like(self.log)
        log[:start] = self.log[:start]
        rr = self.cfg.robot_radius
        # the closest the obstacle-free robot comes from each step on
        ref_after = np.minimum.accumulate(clearance(self.log[:, 1:3], obs, rr)[::-1])[::-1]
        ox, oy, orad = obstacle
        closest, t_closest = math.inf, 0.0
        j = start
        reach_at = 0  # no settling check before this step: the post is within reach there
        while j < self.n:
            row = log[j] = sim.step(j)
            j += 1
            if (c := math.hypot(row[1] - ox, row[2] - oy) - orad - rr) < closest:
                closest, t_closest = c, row[0]
            if j < self.n and j > first and j > reach_at and (j - first) % CHECK_EVERY == 0 and \
                    row[0] >= t_closest + RETURN_HOLD:
                reach_at = self._settled(log, j, obs, closest, ref_after)
                if reach_at < 0:
                    break
        part = log[:j]
        return trial_verdict(part[:, 0], part[:, 1:4], part[:, 4:7], self.scenario.side, self.cfg.rho_d, obs, rr)

    def _settled(self, log: NDArray[np.float64], j: int, obs: NDArray[np.float64], closest: float,
                 ref_after: NDArray[np.float64]) -> int:
        """-1 if the trial's verdict can no longer change at step ``j`` (see the module
        docstring); else the step before which it cannot settle (``j``, or the next step at
        which the post is within reach: checking before it is wasted work, never a
        different verdict)."""
        slack = float(np.hypot(*(log[j - 1, 1:3] - self.log[j - 1, 1:3]))) + DEVIATION
        if ref_after[j] - slack <= closest:
            return j
        # the held return after the closest approach: trial_verdict from that sample on
        # gives the same t_return as on the whole log, at the cost of the rows after it
        i = int(np.argmin(clearance(log[:j, 1:3], obs, self.cfg.robot_radius)))
        part = log[i:j]
        v = trial_verdict(part[:, 0], part[:, 1:4], part[:, 4:7], self.scenario.side, self.cfg.rho_d, obs,
                          self.cfg.robot_radius)
        if not math.isfinite(v.t_return):
            return j
        near = np.flatnonzero(self._within(obs[0], slack, j))
        return j + int(near[0]) if len(near) else -1
