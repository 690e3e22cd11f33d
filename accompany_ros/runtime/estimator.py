"""Person velocity and walking direction from a stream of timestamped positions.

A pocket beacon's orientation is not the walking direction, so only positions are used.
A constant-velocity Kalman filter on (x, y, vx, vy) handles irregular sample intervals
and owns the glitch gate (a jump farther than a person can move is rejected; after
``reinit_after`` rejections in a row the filter restarts there). While the person walks,
a coordinated-turn EKF beside it supplies a turn rate without the linear filter's lag.

The walking direction is the chord of the last ``direction_window`` of path, not the
velocity's direction, which follows every sway of the gait; its rate has the sway
notched out, and a steady turn turns the chord on by its least rate (no lag on a
curve). Below ``heading_speed`` the direction is held (a standing person keeps facing
their way): on stopping, the direction of the last stretch walked, and a standing track
walks again only above RESUME_FACTOR times that speed. The filters assume NOISE_MARGIN
times the source's measured noise where that is below ``meas_sigma``.
docs/modules.md (person estimator) has each choice with its reason.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from accompany_ros.core.geometry import wrap
from accompany_ros.core.motion import STANDING
from accompany_ros.core.params import RulesParams, param
from accompany_ros.core.types import PersonState


@dataclasses.dataclass(frozen=True)
class EstimatorParams:
    """Constant-velocity person tracker."""

    accel_sigma: float = param(1.5, "white-acceleration noise of the walk model", "m/s^2", 0.01, 20.0)
    meas_sigma: float = param(0.03, "largest position measurement noise the filters assume (a quieter source: "
                              "twice its measured noise, at least 5 mm)", "m", 1e-4, 1.0)
    heading_speed: float = param(STANDING, "hold the walking direction below this speed", "m/s", 0.0, 2.0)
    turn_tau: float = param(0.3, "time constant of the turn-rate low-pass", "s", 0.0, 5.0)
    max_speed: float = param(3.0, "fastest a person moves (glitch gate)", "m/s", 0.1, 20.0)
    gate_margin: float = param(0.3, "allowance for noise in the glitch gate", "m", 0.0, 5.0)
    reinit_after: float = param(10.0, "consecutive rejections before restarting the track", "", 1.0, 1000.0)
    max_predict: float = param(0.5, "longest extrapolation ahead of the last sample", "s", 0.0, 5.0)
    heading_sigmas: float = param(3.0, "also hold the direction while the speed is below this many velocity "
                                  "standard deviations (the direction of a noisy velocity is noise)", "", 0.0, 10.0)
    stop_window: float = param(2.0, "on stopping, hold the direction of the last STOP_DISPLACEMENT walked "
                               "within this window (0 = hold the last velocity direction)", "s", 0.0, 10.0)
    turn_model_speed: float = param(0.5, "start the coordinated-turn model above this walking speed "
                                    "(above max_speed: never)", "m/s", 0.05, 20.0)
    speed_sigma: float = param(1.0, "white-noise acceleration along the walk in the turn model", "m/s^2",
                               0.01, 20.0)
    turn_sigma: float = param(1.0, "white-noise turn acceleration in the turn model", "rad/s^2", 0.01, 50.0)
    direction_window: float = param(0.8, "while walking, the direction is that of the displacement over this "
                                    "last stretch of path (0 = the turn model's or the velocity's)", "m", 0.0, 5.0)
    sway_stride: float = param(1.4, "the gait's stride, whose sway is notched out of the reported turn rate "
                               "(0 = no notch)", "m", 0.0, 5.0)


#: on stopping, the direction of this last stretch walked is held (m): long against the
#: track's position noise, short against the walk's curvature
STOP_DISPLACEMENT = 0.3
#: a standing track starts moving again above this multiple of the hold speed
RESUME_FACTOR = 1.5
#: fastest a person turns their walking direction (rad/s, a turn-about in about 1 s): the
#: reported turn rate is clamped to it
MAX_TURN_RATE = math.pi
#: initial velocity standard deviation of a new track (m/s): unknown, walking pace
V0_SIGMA = 1.5
#: quality factor of the sway notch: wide, since strides differ between people and paces
SWAY_Q = 1.0
#: largest step of the sway notch, as w0 times path length (rad): stable and accurate
SWAY_MAX_STEP = 0.5
#: a turn counts as steady where the walking direction turned the same way over this many
#: direction windows of path: a bend shorter than a window turns the chord over less
#: than two (see _update_path_direction)
STEADY_WINDOWS = 2.0


#: the filters assume this many times the measured noise (standard deviations) ...
NOISE_MARGIN = 2.0
#: ... and at least this, m: below it the walk model's own errors dominate
MEAS_FLOOR = 0.005
#: time constant of the measured noise's low-pass, s
NOISE_TAU = 2.0
#: second differences over a longer sample interval (a dropout) are not noise samples, s
NOISE_MAX_DT = 0.1


#: initial uncertainty of the turn model, started from a walking constant-velocity track
TURN_TH0_SIGMA = 0.2  # rad
TURN_V0_SIGMA = 0.3  # m/s
TURN_W0_SIGMA = 0.5  # rad/s


class TurnTracker:
    """Coordinated-turn EKF, state (x, y, heading, speed, turn rate), position measured.

    The person walks at speed v along heading th, which turns at rate w; v and w are
    random walks driven by white noise of ``speed_sigma`` and ``turn_sigma``.
    """

    def __init__(self, p: EstimatorParams, t: float, x: float, y: float, th: float, v: float, r2: float) -> None:
        """``r2``: the position measurement variance, m^2."""
        self.p = p
        self.t = t
        self.x = np.array([x, y, th, v, 0.0])
        self.P = np.diag([r2, r2, TURN_TH0_SIGMA**2, TURN_V0_SIGMA**2, TURN_W0_SIGMA**2])

    def update(self, t: float, x: float, y: float, r2: float) -> None:
        dt = t - self.t
        px, py, th, v, w = (float(a) for a in self.x)
        c, s = math.cos(th), math.sin(th)
        F = np.eye(5)
        F[0, 2], F[0, 3] = -v * s * dt, c * dt
        F[1, 2], F[1, 3] = v * c * dt, s * dt
        F[2, 4] = dt
        G = np.zeros((5, 2))  # (along-track, turn) accelerations into the state
        G[0, 0], G[1, 0], G[3, 0] = 0.5 * dt * dt * c, 0.5 * dt * dt * s, dt
        G[2, 1], G[4, 1] = 0.5 * dt * dt, dt
        Q = G @ np.diag([self.p.speed_sigma**2, self.p.turn_sigma**2]) @ G.T
        xp = np.array([px + v * c * dt, py + v * s * dt, th + w * dt, v, w])
        Pp = F @ self.P @ F.T + Q
        S = Pp[:2, :2] + np.eye(2) * r2
        K = Pp[:, :2] @ np.linalg.inv(S)
        self.x = xp + K @ np.array([x - xp[0], y - xp[1]])
        self.P = Pp - K @ Pp[:2, :]
        # a person does not walk backwards: a negative speed is the filter overshooting a
        # stop (lag and noise), not a turn-about. Read as one, it flipped the walking
        # direction by pi as the person stopped and the robot drove round them to the
        # other side. A real turn-about passes through standing still, where the track
        # hands the direction back to the constant-velocity filter (see _update_turn)
        self.x[3] = max(float(self.x[3]), 0.0)
        self.x[2] = wrap(float(self.x[2]))
        self.t = t

    @property
    def heading(self) -> float:
        return float(self.x[2])

    @property
    def turn_rate(self) -> float:
        return float(self.x[4])


class SwayNotch:
    """Second-order notch at the gait's stride, in path length (a sway that repeats once a
    stride is the same wavelength at any pace), applied to the unwrapped walking
    direction; only the turn rate is taken from its output. ``stride`` 0 passes the
    direction through."""

    def __init__(self, stride: float) -> None:
        self.w0 = 2.0 * math.pi / stride if stride > 0.0 else 0.0
        self.b = self.w0 / SWAY_Q
        self._u = self._z1 = self._z2 = 0.0

    def start(self, direction: float) -> None:
        """At rest on ``direction``: the band-pass state empty, the low-pass on the input."""
        self._u = direction
        self._z1 = direction / (self.w0 * self.w0) if self.w0 else 0.0
        self._z2 = 0.0

    def update(self, turned: float, ds: float) -> float:
        """The direction turned by ``turned`` (rad) over ``ds`` of path (m); returns how
        far the notched direction turned (rad)."""
        before = self._u - self.b * self._z2
        if not self.w0:
            self._u += turned
            return turned
        # state-variable filter z1'' + b z1' + w0^2 z1 = u, stepped semi-implicitly in path
        # length; the notch is the input less the band-pass output b z1'. Substeps keep
        # w0 ds <= SWAY_MAX_STEP: the step is unstable beyond about 2 (a short stride, or
        # a long stretch of path between two samples after a dropout)
        n = max(1, math.ceil(self.w0 * ds / SWAY_MAX_STEP))
        h, du = ds / n, turned / n
        for _ in range(n):
            self._u += du
            self._z2 += (self._u - self.w0 * self.w0 * self._z1 - self.b * self._z2) * h
            self._z1 += self._z2 * h
        return self._u - self.b * self._z2 - before


class PersonEstimator:
    """Feed :meth:`update` with positions; read :meth:`state` at any later time."""

    def __init__(self, params: EstimatorParams | None = None, initial_heading: float = 0.0,
                 rules: RulesParams | None = None) -> None:
        self.p = params or EstimatorParams()
        r = rules or RulesParams()
        # the estimator's switches of core/behaviour.py RULES (the others are its parameters' off values)
        self._resume = RESUME_FACTOR if r.resume_hysteresis else 1.0
        self._steady, self._adaptive = r.steady_turn, r.adaptive_noise
        self.x: NDArray[np.float64] = np.zeros(4)
        self.P: NDArray[np.float64] = np.eye(4)
        self.t: float | None = None
        self.heading = initial_heading
        self.turn_rate = 0.0
        self.rejected_in_row = 0
        self.rejected = 0
        self.restarts = 0  # tracks restarted at a new position after reinit_after rejections
        self._moving = False
        self._trail: collections.deque[tuple[float, float, float]] = collections.deque()
        self.turn: TurnTracker | None = None
        self._path_dir: float | None = None
        self._path_rate = 0.0  # low-passed rate of change of _path_dir, rad/s
        self._sway = SwayNotch(self.p.sway_stride)
        self._unswayed_rate = 0.0  # low-passed rate of change of the notched direction: the turn rate
        # (path length, x, y) of the filtered positions while walking, for direction_window
        self._path: collections.deque[tuple[float, float, float]] = collections.deque()
        self._raw: collections.deque[tuple[float, float, float]] = collections.deque(maxlen=2)
        self._noise2 = self.p.meas_sigma**2  # measured noise variance per axis, m^2
        self._noise_n = 0  # second differences measured
        # (path length, turn rate) over the last direction_window of path
        self._rates: collections.deque[tuple[float, float]] = collections.deque()

    @property
    def initialised(self) -> bool:
        return self.t is not None

    @property
    def velocity_known(self) -> bool:
        """The track's velocity is measured, not the zero it starts from: its standard
        deviation (V0_SIGMA on the first sample) is below ``heading_speed``, the speed the
        estimator already takes as the resolution of a walking direction. A few samples
        after a (re)start: about 0.15 s at VICON's 100 Hz."""
        if self.t is None:
            return False
        return math.sqrt(max(float(self.P[2, 2]), float(self.P[3, 3]))) < self.p.heading_speed

    def reset(self, initial_heading: float | None = None) -> None:
        self.t = None
        self.turn_rate = 0.0
        self.rejected_in_row = 0
        self.turn = None
        self._moving = False
        self._trail.clear()
        self._clear_path()
        # the raw-position history is cleared by _start, which the next sample runs
        self._noise2, self._noise_n = self.p.meas_sigma**2, 0
        if initial_heading is not None:
            self.heading = initial_heading

    def _start(self, t: float, x: float, y: float) -> None:
        self.t = t
        self.x = np.array([x, y, 0.0, 0.0])
        r2 = self.meas_var()
        self.P = np.diag([r2, r2, V0_SIGMA**2, V0_SIGMA**2])
        self.turn_rate = 0.0
        self.rejected_in_row = 0
        self.turn = None
        # the noise measurement must not difference across the jump that restarted the track
        self._raw.clear()

    def _predicted(self, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        q = self.p.accel_sigma**2
        # discretised white acceleration: per axis [[dt^4/4, dt^3/2], [dt^3/2, dt^2]] q
        Q1 = q * np.array([[dt**4 / 4.0, dt**3 / 2.0], [dt**3 / 2.0, dt**2]])
        Q = np.zeros((4, 4))
        Q[np.ix_([0, 2], [0, 2])] = Q1
        Q[np.ix_([1, 3], [1, 3])] = Q1
        return F @ self.x, F @ self.P @ F.T + Q

    def update(self, t: float, x: float, y: float) -> bool:
        """Add one position measurement; returns False if it was gated out.

        Samples at or before the last accepted time are refused (the caller validates
        stamps; this keeps the filter consistent if it does not).
        """
        if not (math.isfinite(t) and math.isfinite(x) and math.isfinite(y)):
            self.rejected += 1
            return False
        if self.t is None:
            self._start(t, x, y)
            return True
        dt = t - self.t
        if dt <= 0.0:
            self.rejected += 1
            return False
        xp, Pp = self._predicted(dt)
        innov = np.array([x - xp[0], y - xp[1]])
        if float(np.hypot(*innov)) > self.p.max_speed * dt + self.p.gate_margin:
            self.rejected += 1
            self.rejected_in_row += 1
            if self.rejected_in_row >= self.p.reinit_after:
                self._start(t, x, y)
                self.restarts += 1
                return True
            return False
        self.rejected_in_row = 0
        self._measure_noise(t, x, y)
        S = Pp[:2, :2] + np.eye(2) * self.meas_var()
        K = Pp[:, :2] @ np.linalg.inv(S)
        self.x = xp + K @ innov
        self.P = (np.eye(4) - K[:, :2] @ np.eye(2, 4)) @ Pp
        self.t = t
        self._update_heading(dt)
        self._update_turn(t, x, y)
        self._update_path_direction(dt)
        return True

    def meas_var(self) -> float:
        """The position measurement variance the filters assume (m^2): NOISE_MARGIN
        times the measured noise, between MEAS_FLOOR and ``meas_sigma`` (see the
        module docstring)."""
        if not self._adaptive:
            return self.p.meas_sigma**2
        return min(self.p.meas_sigma**2, max(NOISE_MARGIN**2 * self._noise2, MEAS_FLOOR**2))

    def _measure_noise(self, t: float, x: float, y: float) -> None:
        """Low-pass the noise variance seen in the second difference of the last three
        raw positions: with intervals dt1, dt2 and r = dt2 / dt1, the residual
        p2 - p1 - r (p1 - p0) of white noise of variance s2 per axis has variance
        (1 + (1 + r)^2 + r^2) s2 per axis. The first samples are averaged (the
        configured noise is only the prior until then), then low-passed over NOISE_TAU."""
        raw = self._raw
        if len(raw) == 2:
            (t0, x0, y0), (t1, x1, y1) = raw
            dt1, dt2 = t1 - t0, t - t1
            if 0.0 < dt1 <= NOISE_MAX_DT and 0.0 < dt2 <= NOISE_MAX_DT:
                r = dt2 / dt1
                dx, dy = x - x1 - r * (x1 - x0), y - y1 - r * (y1 - y0)
                sample = (dx * dx + dy * dy) / (2.0 * (1.0 + (1.0 + r) ** 2 + r * r))
                self._noise_n += 1
                self._noise2 += max(dt2 / (NOISE_TAU + dt2), 1.0 / self._noise_n) * (sample - self._noise2)
        raw.append((t, x, y))

    def _update_path_direction(self, dt: float) -> None:
        """While walking, the walking direction is that of the displacement over the last
        ``direction_window`` of path, turned on by the part of its rate that held through
        the last STEADY_WINDOWS windows (a steady turn; a bend is not extrapolated), and
        the turn rate the low-passed rate of change of the chord (see the module
        docstring). The track replay (sim.person.TrackWalk) defines the direction as the
        chord over +-0.4 m of path about the person; seen causally, the same 0.8 m span
        ends at the person. Until that much has been walked, the velocity's direction
        stays."""
        win = self.p.direction_window
        if win <= 0.0 or not self._moving:
            self._clear_path()
            return
        px, py = float(self.x[0]), float(self.x[1])
        s = self._path[-1][0] + math.hypot(px - self._path[-1][1], py - self._path[-1][2]) if self._path else 0.0
        self._path.append((s, px, py))
        while len(self._path) > 2 and s - self._path[1][0] >= win:
            self._path.popleft()
        s0, x0, y0 = self._path[0]
        if s - s0 < win:
            return
        new = math.atan2(py - y0, px - x0)
        if self._path_dir is not None:
            turned = wrap(new - self._path_dir)
            unswayed = self._sway.update(turned, s - self._path[-2][0])
            a = self._blend(dt, keep=False)
            self._path_rate += a * (turned / dt - self._path_rate)
            self._unswayed_rate += a * (unswayed / dt - self._unswayed_rate)
        else:
            self._sway.start(new)
        self._path_dir = new
        self.turn_rate = self._unswayed_rate
        # the least rate of one sign over the last STEADY_WINDOWS windows (0 if the sign
        # changed) turns the chord on by the half window's time: the chord turns for
        # a window plus the arc at a bend, and for as long as the turn lasts on a curve
        rates = self._rates
        rates.append((s, self._path_rate))
        while rates and rates[0][0] < s - STEADY_WINDOWS * win:
            rates.popleft()
        lo, hi = min(r for _, r in rates), max(r for _, r in rates)
        steady = 0.0 if not self._steady else lo if lo > 0.0 else hi if hi < 0.0 else 0.0
        steady = min(max(steady, -MAX_TURN_RATE), MAX_TURN_RATE)
        speed = max(math.hypot(float(self.x[2]), float(self.x[3])), self._hold_below())
        self.heading = wrap(new + steady * 0.5 * win / speed)

    def _clear_path(self) -> None:
        self._path.clear()
        self._rates.clear()
        self._path_dir, self._path_rate, self._unswayed_rate = None, 0.0, 0.0

    def _update_turn(self, t: float, x: float, y: float) -> None:
        """Run the turn model while walking (see the module docstring)."""
        if not self._moving:
            self.turn = None
        elif self.turn is not None:
            self.turn.update(t, x, y, self.meas_var())
            self.heading, self.turn_rate = self.turn.heading, self.turn.turn_rate
        else:
            vx, vy = float(self.x[2]), float(self.x[3])
            speed = math.hypot(vx, vy)
            if speed >= self.p.turn_model_speed:
                self.turn = TurnTracker(self.p, t, float(self.x[0]), float(self.x[1]), math.atan2(vy, vx), speed,
                                        self.meas_var())

    def _hold_stop_direction(self) -> None:
        """The direction of the last STOP_DISPLACEMENT walked: the velocity's direction
        (and the turn model's, whose speed goes to zero) is noisiest exactly when the
        person slows down, the displacement's is not. A fixed time window was too short
        for a slow final stretch (1 m/s^2 stops cover 0.125 m in their last 0.5 s), so
        the direction fell back to a heading already swung by noise (0.58 rad off)."""
        if self._trail:
            _, x1, y1 = self._trail[-1]
            for _, x0, y0 in reversed(self._trail):
                if math.hypot(x1 - x0, y1 - y0) >= STOP_DISPLACEMENT:
                    self.heading = math.atan2(y1 - y0, x1 - x0)
                    break

    def _hold_below(self) -> float:
        """Speed below which the walking direction is held (m/s)."""
        sigma_v = math.sqrt(max(float(self.P[2, 2] + self.P[3, 3]) / 2.0, 0.0))
        return max(self.p.heading_speed, self.p.heading_sigmas * sigma_v)

    def _update_heading(self, dt: float) -> None:
        vx, vy = float(self.x[2]), float(self.x[3])
        speed, hold = math.hypot(vx, vy), self._hold_below()
        # a standing track resumes only above RESUME_FACTOR x the hold speed: a stop's
        # speed hovers about the threshold, and each restart took the direction of a
        # noisy near-zero velocity (then held it: 0.58 rad off at the figure-8's end)
        if speed < hold or (not self._moving and speed < self._resume * hold):
            # standing (or too uncertain to tell): hold the direction, let the turn rate decay
            if self._moving:
                self._moving = False
                self._hold_stop_direction()
            self.turn_rate *= self._blend(dt, keep=True)
            return
        # low-passed: with dropouts, latency and noise the per-sample direction jitters,
        # and a robot that may not reverse turns a jittered final heading into a loop
        new = math.atan2(vy, vx)
        if not self._moving:
            # walking again, perhaps the other way after a turn on the spot (invisible to
            # a position source): the jump to the new direction is not a turn rate; read
            # as one it threw the desired pose's velocity far beyond walking pace
            self.heading, self.turn_rate = new, 0.0
        self._moving = True
        self._trail.append((self.t or 0.0, float(self.x[0]), float(self.x[1])))
        while self._trail and self._trail[0][0] < (self.t or 0.0) - self.p.stop_window:
            self._trail.popleft()
        if self.turn is not None:
            return  # the turn model supplies the direction and its rate (_update_turn)
        rate = wrap(new - self.heading) / dt
        a = self._blend(dt, keep=False)
        self.turn_rate += a * (rate - self.turn_rate)
        self.heading = new

    def _blend(self, dt: float, keep: bool) -> float:
        tau = self.p.turn_tau
        a = 1.0 if tau <= 0.0 else dt / (tau + dt)
        return 1.0 - a if keep else a

    def state(self, t: float | None = None) -> PersonState:
        """The person at time ``t`` (default: the last sample), extrapolated at constant
        velocity for at most ``max_predict`` seconds."""
        if self.t is None:
            raise RuntimeError("no person measurement yet")
        dt = 0.0 if t is None else min(max(t - self.t, 0.0), self.p.max_predict)
        x, y, vx, vy = (float(v) for v in self.x)
        w = min(max(self.turn_rate, -MAX_TURN_RATE), MAX_TURN_RATE) if self._moving else 0.0
        return PersonState(x + vx * dt, y + vy * dt, wrap(self.heading + w * dt), vx, vy, w)
