"""``accompany bench eval``: evaluation speed against rosbags' raw iteration.

A bag of the usual mix (person PoseStamped 100 Hz, /odom Odometry 50 Hz, /cmd_vel Twist
50 Hz; an hour is 720k messages) is written with rosbags (MCAP) into a temporary folder.
Each measurement runs in a fresh subprocess so its peak resident memory (VmHWM) is
its own: (a) rosbags iterating the raw messages, no deserialization; (b) rosbags with its
generic deserialization of every message; (c) ``evaluate_bag`` end to end (reading, bulk
decoding, alignment, metrics). The issue's target: (c) at least half as fast as (a).

With ``--zero-tail MB`` also (d): ``evaluate_bag`` on a copy left as a SIGKILLed recorder
with a preallocated file leaves it (no metadata.yaml, the MCAP cut before its summary,
then MB of zeros, written sparse): the read must stop at the first zero record, in time
proportional to the readable part (target: 200 MB of zeros in under 5 s).
"""

from __future__ import annotations

import dataclasses
import json
import resource
import shutil
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

MODES = ("raw", "deserialize", "eval")
ZERO_TAIL = "eval_zero_tail"
MCAP_DATA_END = 0x0F  # opcode of the record that closes the data section
MCAP_MAGIC_LEN = 8


@dataclasses.dataclass(frozen=True)
class Measure:
    mode: str
    messages: int
    seconds: float
    peak_rss_mb: float

    @property
    def rate(self) -> float:
        return self.messages / self.seconds if self.seconds > 0 else float("nan")


@dataclasses.dataclass(frozen=True)
class BenchResult:
    duration_s: float
    messages: int
    bag_mb: float
    write_s: float
    measures: dict[str, Measure]

    @property
    def ratio(self) -> float:
        """Evaluation speed over raw iteration speed (target >= 0.5)."""
        return self.measures["eval"].rate / self.measures["raw"].rate


def write_long_bag(path: Path, duration: float) -> int:
    from accompany_ros.evaluate.synth import long_run, our_topics, write_bag

    tc, robot, person, cmd, tp, tr = long_run(duration)
    topics = our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr)
    write_bag(path, topics)
    return sum(len(tp.log_ns) for tp in topics)


def data_end(data: bytes) -> tuple[int, int]:
    """(offset of the DataEnd record, top-level records before it) of an MCAP file."""
    pos, n = MCAP_MAGIC_LEN, 0
    while pos < len(data) and data[pos] != MCAP_DATA_END:
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
        n += 1
    return pos, n


def killed_copy(src: Path, dst: Path, tail_mb: float) -> tuple[Path, int]:
    """Copy bag folder ``src`` to ``dst`` as a SIGKILLed recorder leaves it, followed by
    ``tail_mb`` MB of zeros (sparse: not written); returns (dst, records before the tail)."""
    dst.mkdir(parents=True)
    mcap = next(src.glob("*.mcap"))
    data = mcap.read_bytes()
    cut, records = data_end(data)
    out = dst / mcap.name
    with out.open("wb") as f:
        f.write(data[:cut])
        f.truncate(cut + int(tail_mb * 2**20))
    return dst, records


def measure(mode: str, path: Path) -> dict[str, Any]:
    """One measurement in this process (called in a subprocess by :func:`run`)."""
    from rosbags.highlevel import AnyReader

    from accompany_ros.evaluate.evaluator import EvalOptions, evaluate_bag

    t0 = time.perf_counter()
    n = 0
    if mode in ("eval", ZERO_TAIL):
        res = evaluate_bag(path, EvalOptions())
        if res.metrics is None:
            raise SystemExit(f"evaluation failed: {res.problems}")
        n = res.messages
    else:
        with AnyReader([path]) as r:
            if mode == "raw":
                for _ in r.messages():
                    n += 1
            else:
                for conn, _, raw in r.messages():
                    r.deserialize(raw, conn.msgtype)
                    n += 1
    dt = time.perf_counter() - t0
    return {"mode": mode, "messages": n, "seconds": dt, "peak_rss_mb": peak_rss_kb() / 1024.0}


def peak_rss_kb() -> float:
    """Peak resident memory of this process. VmHWM is reset by exec; ru_maxrss is not (a
    child started by a parent that wrote the bag would report the parent's peak)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return float(line.split()[1])
    except OSError:
        pass
    return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def run(duration: float, keep: Path | None = None, zero_tail_mb: float = 0.0) -> BenchResult:
    with tempfile.TemporaryDirectory() as tmp:
        path = (keep if keep is not None else Path(tmp)) / "bench_eval_bag"
        t0 = time.perf_counter()
        n = write_long_bag(path, duration)
        write_s = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in path.iterdir())
        jobs = [(mode, path) for mode in MODES]
        if zero_tail_mb > 0.0:
            killed = Path(tmp) / "bench_eval_killed"
            shutil.rmtree(killed, ignore_errors=True)
            jobs.append((ZERO_TAIL, killed_copy(path, killed, zero_tail_mb)[0]))
        measures = {}
        for mode, bag in jobs:
            out = subprocess.run([sys.executable, "-m", "accompany_ros.evaluate.speed", mode, str(bag)],
                                 check=True, capture_output=True, text=True)
            d = json.loads(out.stdout)
            measures[mode] = Measure(d["mode"], d["messages"], d["seconds"], d["peak_rss_mb"])
    return BenchResult(duration, n, size / 1e6, write_s, measures)


def to_text(r: BenchResult) -> str:
    lines = [f"bench eval: {r.duration_s:.0f} s bag, {r.messages} messages, {r.bag_mb:.0f} MB (written in {r.write_s:.1f} s)",
             f"{'':34}{'msgs/s':>10}{'seconds':>9}{'peak RSS MB':>13}"]
    names = {"raw": "rosbags raw iteration", "deserialize": "rosbags + generic deserialization",
             "eval": "accompany eval (end to end)"}
    names[ZERO_TAIL] = "eval, killed + zero tail"
    for mode in (*MODES, ZERO_TAIL):
        m = r.measures.get(mode)
        if m is not None:
            lines.append(f"{names[mode]:34}{m.rate:>10.0f}{m.seconds:>9.2f}{m.peak_rss_mb:>13.0f}")
    lines.append(f"eval / raw speed ratio: {r.ratio:.2f} (target >= 0.50)")
    return "\n".join(lines)


def to_json(r: BenchResult) -> str:
    return json.dumps({
        "duration_s": r.duration_s, "messages": r.messages, "bag_mb": r.bag_mb, "write_s": r.write_s,
        "measures": {k: {**dataclasses.asdict(m), "msgs_per_s": m.rate} for k, m in r.measures.items()},
        "eval_over_raw": r.ratio,
    }, indent=2)


if __name__ == "__main__":
    print(json.dumps(measure(sys.argv[1], Path(sys.argv[2]))))
