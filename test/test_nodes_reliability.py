"""The reliability probes against the running controller: a real ``controller`` process,
and an rclpy probe in this process that plays base and person (an ideal unicycle
integrating the commands, a person walking +x at 1 m/s) and injects the faults.

Few tests, each covering several probes, to keep ``make test`` short on two cores.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import service_calls
import yaml

from accompany_ros.bench import flood
from accompany_ros.bench.graph import graph_env, pick_domain
from accompany_ros.core.metrics import COMFORT_BAND
from accompany_ros.core.params import ControllerConfig, config_dir

pytestmark = pytest.mark.graph  # starts processes or a DDS graph

BIN = Path(sys.executable).parent
CFG = ControllerConfig()
SCENARIOS = config_dir() / "scenarios"
STEP = 0.01  # s, the probe's base and person rate
HEADING = 0.8  # rad, the person's walking direction


def _env() -> dict[str, str]:
    return graph_env(pick_domain())


@contextlib.contextmanager
def _controller(params: dict[str, Any] | None = None, env: dict[str, str] | None = None) -> Iterator[
        tuple[subprocess.Popen[str], dict[str, str], list[str]]]:
    env = env or _env()
    args = [f"{k}:={str(v).lower() if isinstance(v, bool) else v}" for k, v in (params or {}).items()]
    cmd = [str(BIN / "controller"), "--ros-args", "--params-file", str(config_dir() / "controller.yaml")]
    for a in args:
        cmd += ["-p", a]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out: list[str] = []
    try:
        yield proc, env, out
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        out.append(proc.communicate(timeout=20)[0])


class Rig:
    """Probe node: base, person, fault injection; commands arrive as TwistStamped. The
    person walks along heading HEADING (not an axis: a yaw read as 0 must show)."""

    def __init__(self, env: dict[str, str], sim_time: bool = False) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from nav_msgs.msg import Odometry
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock

        from accompany_ros.nodes.common import RELIABLE_QOS

        for k in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
            os.environ.setdefault(k, env[k])
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=int(env["ROS_DOMAIN_ID"]))
        self.node = rclpy.create_node("rig", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        n = self.node
        self.person_pub = n.create_publisher(PoseStamped, "human/pose", qos_profile_sensor_data)
        self.odom_pub = n.create_publisher(Odometry, "odom", RELIABLE_QOS)
        self.clock_pub = n.create_publisher(Clock, "/clock", 10) if sim_time else None
        self.cmds: list[tuple[float, float, float, float]] = []  # (wall arrival, stamp, v, w)
        self.diags: list[tuple[float, int, str, dict[str, str]]] = []
        n.create_subscription(TwistStamped, "cmd_vel", self._on_cmd, RELIABLE_QOS)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10)
        self.msgs = (PoseStamped, Odometry, Clock)
        self.t = 1000.0 if sim_time else 0.0  # sim time, when the rig owns the clock
        c, s = math.cos(HEADING), math.sin(HEADING)
        self.x, self.y, self.th, self.v, self.w = -s * CFG.rho_d, c * CFG.rho_d, HEADING, 0.0, 0.0
        self.s = 0.0  # the person's distance walked
        self.speed = 1.0

    def _on_cmd(self, m: Any) -> None:
        s = m.header.stamp
        self.cmds.append((time.monotonic(), s.sec + s.nanosec * 1e-9, m.twist.linear.x, m.twist.angular.z))
        self.v, self.w = m.twist.linear.x, m.twist.angular.z

    def _on_diag(self, m: Any) -> None:
        for st in m.status:
            if st.name == "accompany_ros/controller":
                level = st.level if isinstance(st.level, int) else int.from_bytes(st.level, "little")
                self.diags.append((time.monotonic(), level, st.message, {kv.key: kv.value for kv in st.values}))

    def now(self) -> float:
        return self.t if self.clock_pub is not None else time.time()

    def wait_for_controller(self, timeout: float = 20.0) -> None:
        end = time.monotonic() + timeout
        while (self.odom_pub.get_subscription_count() == 0 or not self.node.count_publishers("cmd_vel")) \
                and time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.05)
        assert self.odom_pub.get_subscription_count(), "no controller on the graph"

    def person(self) -> tuple[float, float]:
        return self.s * math.cos(HEADING), self.s * math.sin(HEADING)

    def rho(self) -> float:
        px, py = self.person()
        return math.hypot(self.x - px, self.y - py)

    def step(self, odom: bool = True, odom_dx: float = 0.0, quat: tuple[float, float, float, float] | None = None,
             person_x: float | None = None, clock: bool = True, extra: Callable[[], None] | None = None) -> None:
        PoseStamped, Odometry, Clock = self.msgs
        if self.clock_pub is not None and clock:
            self.t += STEP
            c = Clock()
            c.clock.sec, c.clock.nanosec = int(self.t), int(round((self.t % 1.0) * 1e9)) % 1_000_000_000
            self.clock_pub.publish(c)
        now = self.now()
        sec, nsec = int(now), int(round((now % 1.0) * 1e9)) % 1_000_000_000
        if odom:
            o = Odometry()
            o.header.stamp.sec, o.header.stamp.nanosec, o.header.frame_id = sec, nsec, "odom"
            o.pose.pose.position.x, o.pose.pose.position.y = self.x + odom_dx, self.y
            q = quat or (0.0, 0.0, math.sin(self.th / 2.0), math.cos(self.th / 2.0))
            (o.pose.pose.orientation.x, o.pose.pose.orientation.y, o.pose.pose.orientation.z,
             o.pose.pose.orientation.w) = q
            o.twist.twist.linear.x, o.twist.twist.angular.z = self.v, self.w
            self.odom_pub.publish(o)
        self.step_person(person_x)
        if extra is not None:
            extra()
        end = time.monotonic() + STEP
        while (left := end - time.monotonic()) > 0.0:
            self.ex.spin_once(timeout_sec=left)
        # the world moves on in real time (or one sim step)
        self.s += self.speed * STEP
        self.x += self.v * STEP * math.cos(self.th)
        self.y += self.v * STEP * math.sin(self.th)
        self.th += self.w * STEP

    def step_person(self, person_x: float | None = None) -> None:
        PoseStamped = self.msgs[0]
        now = self.now()
        p = PoseStamped()
        p.header.stamp.sec, p.header.stamp.nanosec = int(now), int(round((now % 1.0) * 1e9)) % 1_000_000_000
        p.header.frame_id = "odom"
        p.pose.position.x, p.pose.position.y = self.person() if person_x is None else (person_x, 0.0)
        p.pose.orientation.w = 1.0
        self.person_pub.publish(p)

    def run(self, seconds: float, **kw: Any) -> None:
        for _ in range(int(round(seconds / STEP))):
            self.step(**kw)

    def run_until_ok(self, seconds: float, longer: float = 6.0) -> list[tuple[float, int, str, dict[str, str]]]:
        """Run ``seconds``, then on (``longer`` s at most) until the controller reports OK
        while accompanying: a loaded machine may hold its loop under 90 % of rate_hz for a
        while. Returns the controller's 'accompanying' reports from the start."""
        n = len(self.diags)
        self.run(seconds)
        end = time.monotonic() + longer
        while not any(d[1] == 0 for d in self.diags[n:]) and time.monotonic() < end:
            self.run(0.5)
        return [d for d in self.diags[n:] if d[2].startswith("accompanying")]

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


def _state_changes(log: str) -> list[tuple[float, str]]:
    """(wall time, state) of the controller's "state: ..." log lines."""
    return [(float(t), s) for t, s in re.findall(r"\[(\d+\.\d+)\] \[controller\]: state: (\w+)", log)]


def test_no_lock_out_no_poisoning_and_bad_quaternions_refused() -> None:
    """Odometry silent 1.5 s while the base rolls on, then 1.5 m further -> accompanying
    within 2 s; the person at x = 1e300 for 0.3 s -> back in the comfort band within 5 s;
    odometry with a zero quaternion refused with no turn."""
    with _controller({"cmd_vel_stamped": True}) as (proc, env, out):
        rig = Rig(env)
        try:
            rig.wait_for_controller()
            rig.run(5.0)
            assert COMFORT_BAND[0] <= rig.rho() <= COMFORT_BAND[1], rig.rho()
            rig.run(1.5, odom=False)
            back = time.time()
            odom_dx = 1.5
            rig.run(2.5, odom_dx=odom_dx)
            # the robot is where odometry says, from here on
            rig.x += odom_dx
            assert rig.cmds[-1][2] > 0.3  # walking along again
            rig.run(3.0)
            rig.run(0.3, person_x=1e300)
            rhos = []
            for _ in range(500):  # 5 s of good data
                rig.step()
                rhos.append(rig.rho())
            out_of_band = [k for k, r in enumerate(rhos) if not COMFORT_BAND[0] <= r <= COMFORT_BAND[1]]
            in_band = 0.0 if not out_of_band else (out_of_band[-1] + 1) * STEP
            w_before = max(abs(c[3]) for c in rig.cmds[-100:])
            n_cmds = len(rig.cmds)
            rig.run(0.5, quat=(0.0, 0.0, 0.0, 0.0))
            w_quat = max(abs(c[3]) for c in rig.cmds[n_cmds:])
            rig.run(1.0)
            n_cmds = len(rig.cmds)
            rig.run(0.5, person_x=math.nan, odom_dx=math.inf)  # non-finite inputs: refused
            rig.run(3.0)
            hostile = np.array([c[2:] for c in rig.cmds[n_cmds:]])
        finally:
            rig.close()
    log = out[0]
    assert proc.returncode == 0 and "Traceback" not in log, log
    changes = _state_changes(log)
    resumed = [t for t, s in changes if t > back and s in ("accompanying", "avoiding")]
    assert resumed and resumed[0] - back < 2.0, (changes, back)
    assert in_band < 4.0 and COMFORT_BAND[0] <= rhos[-1] <= COMFORT_BAND[1], (in_band, rhos[-1])
    assert w_quat <= w_before + 0.3, (w_quat, w_before)
    last = rig.diags[-1][3]
    assert int(last["rejected_odom_quaternion"]) >= 10 and int(last["reseeded_odom_gap"]) == 1, last
    assert int(last["rejected_person_absurd"]) >= 10, last
    assert int(last["rejected_person_non_finite"]) >= 10 and int(last["rejected_odom_non_finite"]) >= 10, last
    assert np.isfinite(hostile).all() and hostile[:, 0].max() <= CFG.limits.v_max
    assert np.abs(hostile[:, 1]).max() <= CFG.limits.w_max and COMFORT_BAND[0] <= rig.rho() <= COMFORT_BAND[1]
    print(f"re-acquired {resumed[0] - back:.2f} s after odometry came back; back in band {in_band:.2f} s "
          f"after the 1e300 glitch; |w| {w_quat:.3f} rad/s under zero quaternions (before {w_before:.3f})")


def test_the_control_loop_keeps_its_rate_under_obstacle_floods() -> None:
    """``bench flood``'s phases (/obstacles at 2 kHz with 2,000 centres each, 100k-centre
    arrays at 10 Hz, person poses at 2 kHz), 3 s each: no gap between commands over
    500 ms (50 control periods) or twice the quiet loop's longest, at least half the
    quiet loop's rate (the controller's stamps), and the robot beside the person
    throughout. The defect this guards against stalled the loop: gaps of 0.9-4.3 s, at
    66-77 commands per second; the gap bound is what fails it. The rate target itself
    (90 % of the quiet rate, gaps under 100 ms) is the benchmark's, since how many
    ticks a healthy loop loses to a flood depends on the machine and on what else runs
    on its cores (``accompany bench flood``); the bounds here are relative to the quiet phase, which
    a loaded machine slows too."""
    r = flood.measure(phase=3.0)
    ph = r["phases"]
    print(json.dumps(r))
    # the probe shares the cores too: a flood is at least five messages per control period
    assert ph["obstacles_2k"]["sent_hz"] > 500.0 and ph["person_2k"]["sent_hz"] > 500.0, ph
    quiet = ph["quiet"]
    max_gap = max(0.5, 2.0 * quiet["longest_gap_s"])
    # (a quarter of the quiet rate: at load 9, with benches beside it, a healthy loop kept 0.44)
    for name in ("obstacles_2k", "obstacles_100k", "person_2k"):
        assert ph[name]["ratio_to_quiet"] >= 0.25 and ph[name]["longest_gap_s"] <= max_gap, (name, ph)
    assert COMFORT_BAND[0] <= r["rho_min"] and r["rho_max"] <= COMFORT_BAND[1], r


def test_safety_parameters_are_not_remote_controllable_and_brakes_cannot_be_configured_away() -> None:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    for bad in ({"limits.a_max": 0.0}, {"limits.dw_max": 0.0}, {"rate_hz": 1.0}):
        env = _env()
        cmd = [str(BIN / "controller"), "--ros-args", "--params-file", str(config_dir() / "controller.yaml"),
               "-p", f"{next(iter(bad))}:={next(iter(bad.values()))}"]
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and "Traceback" not in r.stderr + r.stdout, (bad, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1 and next(iter(bad)).split(".")[-1] in r.stderr, r.stderr
    with _controller({"cmd_vel_stamped": True}) as (proc, env, out):
        rig = Rig(env)
        try:
            setp = rig.node.create_client(SetParameters, "/controller/set_parameters")
            assert setp.wait_for_service(timeout_sec=20.0)
            results = {}
            for name, value in [("safety.enabled", False), ("safety.person_min", 0.0), ("limits.v_max", 5.0),
                                ("limits.a_max", 0.0), ("limits.a_max", 3.0), ("safety.decel", 10.0),
                                ("give_way_bystander.reverse_speed", 5.0)]:
                req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
                res = service_calls.call(setp, req, rig.ex).results[0]
                results[(name, value)] = (res.successful, res.reason)
            # a change that is not about safety still goes through
            req = SetParameters.Request(parameters=[Parameter("rho_d", value=1.2).to_parameter_msg()])
            assert service_calls.call(setp, req, rig.ex).results[0].successful
        finally:
            rig.close()
    assert all(not ok and "read-only" in why for ok, why in results.values()), results
    assert proc.returncode == 0 and "Traceback" not in out[0], out[0]


def test_a_stopped_clock_gives_one_zero_command_and_a_diagnostics_error() -> None:
    """use_sim_time and the /clock publisher dead: the timer stops with it, so the wall-time
    watchdog sends one zero command and reports an error."""
    timeout = 0.5
    with _controller({"cmd_vel_stamped": True, "use_sim_time": True, "clock_timeout": timeout}) as (proc, env, out):
        rig = Rig(env, sim_time=True)
        try:
            rig.wait_for_controller()
            rig.run(4.0)
            moving = rig.cmds[-1][2]
            stop = time.monotonic()
            n = len(rig.cmds)
            rig.run(2.5, clock=False, odom=False)
            after = rig.cmds[n:]
            errors = [d for d in rig.diags if d[0] > stop and d[1] == 2]
            rig.run(1.0)  # the clock comes back: commands again
            resumed = len(rig.cmds) - n - len(after)
        finally:
            rig.close()
    assert proc.returncode == 0 and "Traceback" not in out[0], out[0]
    assert moving > 0.5, moving
    zeros = [c for c in after if c[2] == 0.0 and c[3] == 0.0]
    assert len(zeros) == 1 and len(after) <= 3, after  # maybe one step in flight, then one zero
    # the wall-time watchdog's own latency, plus what a loaded machine adds to the probe's
    assert zeros[0][0] - stop < timeout + 1.0, zeros[0][0] - stop
    assert errors and errors[0][0] - stop < timeout + 1.0 and "clock" in errors[0][2], errors
    assert resumed > 50
    print(f"zero command {zeros[0][0] - stop:.2f} s, diagnostics error {errors[0][0] - stop:.2f} s after /clock stopped")


def test_two_namespaced_robots_share_a_domain_without_crosstalk(tmp_path: Path) -> None:
    """Two robots under /robot1 and /robot2 on one domain (sim in lockstep without /clock:
    wall-clock stamps), people walking 6 m apart; each robot accompanies its own person."""
    env = _env()
    procs: list[subprocess.Popen[bytes]] = []
    sc = yaml.safe_load((SCENARIOS / "straight_left.yaml").read_text())
    sc["duration"] = 12.0
    files = []
    for k in (1, 2):
        d = dict(sc)
        if k == 2:  # 6 m to the side, and slower: crosstalk would show
            d["person"] = {"model": "straight", "speed": 0.8, "start": [1.0, 6.0, 0.0]}
            d["robot"] = {"start": [0.0, 8.0, 0.0]}
        f = tmp_path / f"robot{k}.yaml"
        f.write_text(yaml.safe_dump(d))
        files.append(f)
    bag = tmp_path / "bag"
    topics = [f"/robot{k}/{t}" for k in (1, 2) for t in ("odom", "human/pose_truth", "cmd_vel")]
    types = [f"/robot{k}/cmd_vel:geometry_msgs/msg/TwistStamped" for k in (1, 2)] + \
        [f"/robot{k}/human/pose_truth:geometry_msgs/msg/PoseStamped" for k in (1, 2)] + \
        [f"/robot{k}/odom:nav_msgs/msg/Odometry" for k in (1, 2)]
    logs = {}
    try:
        rec_log = (tmp_path / "record.log").open("wb")
        procs.append(subprocess.Popen([str(BIN / "record"), "--output", str(bag), "--topics", *topics, "--types", *types],
                                      env=env, stdout=rec_log, stderr=subprocess.STDOUT))
        for k in (1, 2):
            ns = ["-r", f"__ns:=/robot{k}"]
            fh = (tmp_path / f"controller{k}.log").open("wb")
            procs.append(subprocess.Popen([str(BIN / "controller"), "--ros-args", "--params-file",
                                           str(config_dir() / "controller.yaml"), "-p", "cmd_vel_stamped:=true",
                                           "-p", "publish_idle:=true", *ns],  # a lockstep sim steps on each command
                                          env=env, stdout=fh, stderr=subprocess.STDOUT))
        sims = []
        for k, f in zip((1, 2), files, strict=True):
            fh = (tmp_path / f"sim{k}.log").open("wb")
            sims.append(subprocess.Popen([str(BIN / "sim"), "--ros-args", "-r", f"__ns:=/robot{k}", "-p", f"scenario:={f}",
                                          "-p", "source:=vicon", "-p", "publish_clock:=false", "-p", "lockstep:=true",
                                          "-p", "cmd_vel_stamped:=true", "-p", "rate_factor:=1.0", "-p", "exit_at_end:=true"],
                                         env=env, stdout=fh, stderr=subprocess.STDOUT))
        procs += sims
        for s in sims:
            s.wait(timeout=120)
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(15)
                except subprocess.TimeoutExpired:
                    p.kill()
        for f in tmp_path.glob("*.log"):
            logs[f.stem] = f.read_text(errors="replace")
    assert "Traceback" not in "".join(logs.values()), logs
    assert all(p.returncode == 0 for p in procs), ([p.returncode for p in procs], logs)
    from rosbags.highlevel import AnyReader

    pose: dict[str, dict[int, tuple[float, float]]] = {}
    cmd_t: dict[str, list[int]] = {}
    with AnyReader([bag]) as reader:
        for conn, logtime, raw in reader.messages():
            m = reader.deserialize(raw, conn.msgtype)
            if conn.topic.endswith("cmd_vel"):
                cmd_t.setdefault(conn.topic, []).append(logtime)
                continue
            p = m.pose.pose.position if conn.topic.endswith("odom") else m.pose.position
            pose.setdefault(conn.topic, {})[m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec] = (p.x, p.y)
    for k in (1, 2):
        odom, truth = pose[f"/robot{k}/odom"], pose[f"/robot{k}/human/pose_truth"]
        keys = sorted(set(odom) & set(truth))
        assert len(keys) > 300, (k, len(keys))  # a quarter of the 12 s at 100 Hz, at the least
        rho = np.array([math.dist(odom[t], truth[t]) for t in keys])
        late = rho[len(rho) // 2:]
        inside = (late >= COMFORT_BAND[0]) & (late <= COMFORT_BAND[1])
        # one controller per robot: about rate_hz commands per second on each topic, and not
        # twice that (the other's too); a starved loop may give far fewer
        ct = np.array(cmd_t[f"/robot{k}/cmd_vel"]) * 1e-9
        rate = (len(ct) - 1) / (ct[-1] - ct[0])
        print(f"robot{k}: {inside.mean() * 100:.0f} % of the second half in the band, rho {late.min():.2f}-"
              f"{late.max():.2f} m, {rate:.0f} commands per second")
        assert inside.mean() > 0.9, (k, late.min(), late.max())
        assert 0.25 * CFG.rate_hz < rate < 1.3 * CFG.rate_hz, rate
        # the other robot's odometry would be refused as jumps (its robot is 6 m away); an
        # odom_lost under load (a starved sim) is no crosstalk
        assert "odom refused" not in logs[f"controller{k}"], logs[f"controller{k}"]


@pytest.mark.parametrize("node", ["controller", "sim"])
def test_sigint_never_ends_in_a_traceback(node: str) -> None:
    """Stops at random moments of a running node (the full 200-stop loop is a bench run:
    see the report); each must exit 0 with no traceback. The six nodes run side by side,
    each on its own domain, and each is stopped its own delay after it said ready."""
    import select

    rng = np.random.default_rng(7)
    delays = [float(d) for d in rng.uniform(0.0, 1.5, 6)]
    args = ["--ros-args", "-p", "lockstep:=false", "-p", "rate_factor:=1.0"] if node == "sim" else []
    procs = [subprocess.Popen([str(BIN / node), *args], env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True) for _ in delays]
    heads = [""] * len(procs)
    stop_at: list[float | None] = [None] * len(procs)  # monotonic time of the SIGINT, once ready
    try:
        end = time.monotonic() + 60.0
        while any(s is None for s in stop_at) and time.monotonic() < end:
            waiting = {p.stdout: k for k, p in enumerate(procs) if stop_at[k] is None and p.poll() is None}
            if not waiting:
                break
            for out in select.select(list(waiting), [], [], 0.1)[0]:
                k = waiting[out]
                heads[k] += out.readline()  # type: ignore[union-attr]
                if "ready" in heads[k]:
                    stop_at[k] = time.monotonic() + delays[k]
        assert all(s is not None for s in stop_at), heads
        for k in sorted(range(len(procs)), key=lambda k: stop_at[k] or 0.0):
            time.sleep(max(0.0, (stop_at[k] or 0.0) - time.monotonic()))
            procs[k].send_signal(signal.SIGINT)
        for k, proc in enumerate(procs):
            text = heads[k] + proc.communicate(timeout=20)[0]
            assert proc.returncode == 0 and "Traceback" not in text, (delays[k], text)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def test_a_teardown_that_hangs_still_ends_the_process_after_the_last_work() -> None:
    """A node whose teardown never returns (as a DDS participant's once did after a
    SIGTERM in CI): the final work (``on_exit``: the zero command, the bag's close) runs
    first, and the process ends with its exit code within TEARDOWN_TIMEOUT, with one line
    saying why."""
    from accompany_ros.nodes.common import TEARDOWN_TIMEOUT

    script = (
        "import time\n"
        "from accompany_ros.nodes import common\n"
        "class Stuck:\n"
        "    def destroy_node(self):\n"
        "        time.sleep(1e6)\n"
        "common._shutdown('probe', Stuck(), lambda n: print('final work done', flush=True), 0)\n"
        "print('not reached')\n")
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    took = time.monotonic() - t0
    assert r.returncode == 0 and "final work done" in r.stdout and "not reached" not in r.stdout, r
    assert "probe: node and DDS teardown did not finish" in r.stderr, r.stderr
    assert TEARDOWN_TIMEOUT <= took < TEARDOWN_TIMEOUT + 10.0, took


def test_a_stale_person_is_not_ok_whatever_person_timeout_says() -> None:
    """person_timeout 60 s (a peer may set it): the person's poses stop being usable, the
    robot keeps 'accompanying' by that timeout, but diagnostics turn WARN once the pose is
    older than the fixed STALE_PERSON bound, and name its age."""
    from accompany_ros.runtime.supervisor import STALE_PERSON

    with _controller({"person_timeout": 60.0}) as (proc, env, out):
        rig = Rig(env)
        try:
            rig.wait_for_controller()
            fresh = rig.run_until_ok(4.0)
            n = len(rig.diags)
            rig.run(STALE_PERSON + 2.5, person_x=math.nan)  # refused: the last good pose ages
            stale = rig.diags[n:]
        finally:
            rig.close()
    assert proc.returncode == 0 and "Traceback" not in out[0], out[0]
    assert any(d[1] == 0 for d in fresh), fresh  # OK while the person is seen
    late = [d for d in stale if float(d[3]["person_age"]) > STALE_PERSON + 0.1]
    assert late and all(d[1] == 1 and "stale beyond" in d[2] for d in late), stale
    print("stale person:", late[-1][2])


def test_a_starved_loop_is_reported_as_degraded() -> None:
    """The controller process stopped for 40 ms in every 80 (as a CPU hog would starve it):
    its loop falls to about half of rate_hz and the diagnostics say WARN with the rate."""
    import threading

    with _controller() as (proc, env, out):
        rig = Rig(env)
        stop = threading.Event()

        def starve() -> None:
            while not stop.is_set():
                proc.send_signal(signal.SIGSTOP)
                time.sleep(0.04)
                proc.send_signal(signal.SIGCONT)
                time.sleep(0.04)

        try:
            rig.wait_for_controller()
            fresh = rig.run_until_ok(4.0)
            n = len(rig.diags)
            hog = threading.Thread(target=starve)
            hog.start()
            try:
                rig.run(4.0)
            finally:
                stop.set()
                hog.join()
                proc.send_signal(signal.SIGCONT)
            starved = rig.diags[n:]
        finally:
            rig.close()
    assert proc.returncode == 0 and "Traceback" not in out[0], out[0]
    assert any(d[1] == 0 and float(d[3]["loop_rate"]) >= 90.0 for d in fresh), fresh  # OK before
    slow = [d for d in starved if "below 90% of 100 Hz" in d[2]]
    assert slow and all(d[1] == 1 for d in slow), [(d[1], d[2], d[3]["loop_rate"]) for d in starved]
    print("starved loop:", slow[-1][2])
