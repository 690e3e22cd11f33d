"""``accompany bench record``: what the recorder keeps at multiples of the demo's rates.

For each factor a fresh ``record`` process and ``bench/load_pub.py`` (every message
numbered) run on a private localhost graph: the publisher waits for the recorder's
subscriptions, publishes for ``duration`` seconds, the recorder is stopped with SIGINT a
second after the publisher's end, and the bag is read back. Per factor: messages
published and recorded per topic, the messages lost, and the recorder's CPU time per
message recorded (its CPU seconds from the start of publishing to the stop, from
/proc; start-up is not charged). Target: nothing lost at ten times the demo's rates
(exit 1 if missed). Reliable streams must be complete; a best-effort stream (the person
pose, obstacles) may lose samples in DDS itself on a starved machine, which the loss
columns show apart.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader

from accompany_ros.bench.graph import GraphError, bin_dir, graph_env, pick_domain, stop

#: the factor the target is checked at: ten times the demo's rates
TARGET_FACTOR = 10.0
#: the recorder is stopped this long after the publisher's end (s): its queues drain
DRAIN_S = 1.0
PUBLISHER_TIMEOUT = 60.0  # s beyond the publishing itself


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime


def sequence(topic: str, msg: Any) -> int:
    """The number load_pub gave a message (``linear.y`` of a plain Twist, else the stamp)."""
    if topic.endswith("cmd_vel"):
        return int(msg.linear.y)
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def recorded(bag: Path) -> dict[str, set[int]]:
    """The message numbers in a bag written from load_pub, per topic."""
    out: dict[str, set[int]] = {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, set()).add(sequence(conn.topic, reader.deserialize(raw, conn.msgtype)))
    return out


def start_record(bag: Path, env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    """A ``record`` process of the demo's topics (``/cmd_vel`` a plain Twist, as load_pub sends it)."""
    return subprocess.Popen([str(bin_dir() / "record"), "--output", str(bag), "--cmd-vel-twist"], env=env,
                            stdout=log.open("wb"), stderr=subprocess.STDOUT)


def start_load_pub(env: dict[str, str], log: Path, duration: float, factor: float,
                   errors: Path | None = None) -> subprocess.Popen[bytes]:
    """load_pub at ``factor`` times the demo's rates for ``duration`` s; counts and marks
    go to ``log``, its stderr to ``errors`` (default: discarded)."""
    return subprocess.Popen([sys.executable, "-m", "accompany_ros.bench.load_pub", "--factor", str(factor),
                             "--duration", str(duration), "--log", str(log)], env=env, stdout=subprocess.DEVNULL,
                            stderr=errors.open("wb") if errors is not None else subprocess.DEVNULL)


def measure(factor: float, duration: float, out: Path, domain: int) -> dict[str, Any]:
    """One recorder against load_pub at ``factor`` times the demo's rates (see the module docstring)."""
    from accompany_ros.nodes.record_node import BEST_EFFORT_TOPICS

    env = graph_env(domain)
    out.mkdir(parents=True, exist_ok=True)
    bag, log = out / "bag", out / "pub.json"
    started = Path(str(log) + ".started")
    rec = start_record(bag, env, out / "record.log")
    pub = start_load_pub(env, log, duration, factor, out / "pub.log")
    try:
        end = time.monotonic() + PUBLISHER_TIMEOUT
        while not started.exists() and pub.poll() is None and time.monotonic() < end:
            time.sleep(0.01)
        cpu0 = _cpu_s(rec.pid)
        pub.wait(PUBLISHER_TIMEOUT + duration)
        time.sleep(DRAIN_S)
        cpu1 = _cpu_s(rec.pid)
    except (subprocess.TimeoutExpired, OSError) as err:
        raise GraphError(f"bench record: the publisher or the recorder did not run ({err}); see {out}") from err
    finally:
        stop(pub)
        code = stop(rec)
    if code != 0 or not log.exists():
        raise GraphError(f"bench record: record exited {code} or load_pub wrote no log; see {out}")
    sent = json.loads(log.read_text())["counts"]
    got = recorded(bag)
    best_effort = {"/" + t for t in BEST_EFFORT_TOPICS}
    topics = {t: {"published": n, "recorded": len(got.get(t, set())), "lost": n - len(got.get(t, set())),
                  "best_effort": t in best_effort} for t, n in sent.items()}
    total = sum(v["recorded"] for v in topics.values())
    return {"factor": factor, "topics": topics, "recorded": total,
            "lost_reliable": sum(v["lost"] for v in topics.values() if not v["best_effort"]),
            "lost_best_effort": sum(v["lost"] for v in topics.values() if v["best_effort"]),
            "recorder_cpu_us_per_msg": 1e6 * (cpu1 - cpu0) / max(total, 1)}


def add_record_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--factors", type=float, nargs="+", default=[1.0, 10.0, 20.0, 40.0],
                   help="multiples of the demo's rates")
    p.add_argument("--duration", type=float, default=4.0, help="seconds of publishing per factor")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_record)


def run_record(args: argparse.Namespace) -> int:
    if any(f <= 0.0 for f in args.factors) or args.duration <= 0.0:
        raise GraphError("bench record: factors and duration must be positive")
    with tempfile.TemporaryDirectory(prefix="bench_record_") as tmp:
        runs = [measure(f, args.duration, Path(tmp) / f"x{f:g}", pick_domain()) for f in args.factors]
    at_target = [r for r in runs if r["factor"] == TARGET_FACTOR]
    met = all(r["lost_reliable"] == 0 and r["lost_best_effort"] == 0 for r in at_target) if at_target else None
    if args.json:
        print(json.dumps({"runs": runs, "target": {"factor": TARGET_FACTOR, "lost": 0}, "met": met}, indent=2))
    else:
        print(f"{'factor':>6s} {'msg/s':>7s} {'recorded':>9s} {'lost rel.':>9s} {'lost b.e.':>9s} {'us/msg':>7s}")
        for r in runs:
            rate = sum(v["published"] for v in r["topics"].values()) / args.duration
            print(f"{r['factor']:6g} {rate:7.0f} {r['recorded']:9d} {r['lost_reliable']:9d} "
                  f"{r['lost_best_effort']:9d} {r['recorder_cpu_us_per_msg']:7.0f}")
        print(f"target: nothing lost at {TARGET_FACTOR:g}x the demo's rates: "
              + ("not measured" if met is None else "met" if met else "MISSED"))
    return 1 if met is False else 0

