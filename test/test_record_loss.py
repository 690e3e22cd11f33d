"""The recorder loses nothing: SIGKILL mid-run keeps all but the last flush period, an
unwritable folder is one line at start, 10x the demo's rates are recorded in full, and
--duration ends with a closed bag."""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from accompany_ros.bench import record_load
from accompany_ros.bench.graph import graph_env, pick_domain
from accompany_ros.bench.record_load import recorded, start_load_pub, start_record
from accompany_ros.evaluate.repair import repair

pytestmark = pytest.mark.graph  # starts processes or a DDS graph

BIN = Path(sys.executable).parent
FLUSH = 0.5  # s, the recorder's default flush period
#: a message older than this at the kill must be in the bag (flush period + DDS and scheduling
#: slack on a loaded machine); without the flush a kill loses all since the start
LOSS_BOUND = FLUSH + 1.0


def _env() -> dict[str, str]:
    return graph_env(pick_domain())


def test_sigkill_loses_at_most_the_last_flush(tmp_path: Path) -> None:
    env = _env()
    bag = tmp_path / "bag"
    rec = start_record(bag, env, tmp_path / "record.log")
    pub = start_load_pub(env, tmp_path / "pub.json", duration=6.0, factor=1.0)
    started = tmp_path / "pub.json.started"
    end = time.monotonic() + 30.0
    while not started.exists() and time.monotonic() < end:  # discovery is slow on a loaded machine
        time.sleep(0.05)
    assert started.exists(), "publisher never started"
    time.sleep(random.uniform(2.5, 4.5))  # a random moment while messages flow
    t_kill = time.time()
    rec.send_signal(signal.SIGKILL)
    rec.wait(10)
    pub.wait(30)
    log = json.loads((tmp_path / "pub.json").read_text())
    lines = repair(bag)  # a killed bag has no summary and no metadata.yaml
    assert any("recovered" in ln for ln in lines), lines
    got = recorded(bag)
    report = {}
    for topic, marks in log["marks"].items():
        # messages published at least LOSS_BOUND before the kill: all must be there
        old = [k for k, t in marks if t < t_kill - LOSS_BOUND]
        assert old, (topic, marks)
        # from the first message the recorder had: a best-effort sample sent while the
        # reader's side of discovery was still settling is not the flush's loss
        first = min(got.get(topic, {0}))
        assert first <= 10, (topic, first)
        must = set(range(first, max(old) + 1))
        missing = must - got.get(topic, set())
        report[topic] = (len(must), len(got.get(topic, set())), len(missing))
        assert not missing, (topic, sorted(missing)[:10], report)
    print("sigkill (must, recorded, missing):", report)


def test_unwritable_folder_is_one_line_at_start(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    for target in (blocker / "bag", Path("/proc/accompany_bag")):  # tests run as root: permissions do not stop it
        r = subprocess.run([str(BIN / "record"), "--output", str(target)], env=_env(), capture_output=True,
                           text=True, timeout=30)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert r.returncode == 2 and len(lines) == 1 and lines[0].startswith(f"record: cannot create bag {target}"), r


def test_ten_times_the_demo_rates_drops_nothing(tmp_path: Path) -> None:
    r = record_load.measure(record_load.TARGET_FACTOR, 4.0, tmp_path, pick_domain())
    print("published, recorded at 10x:", r["topics"])
    # a stop signal is no exception in a callback (the events executor logs those as FATAL)
    assert "FATAL" not in (tmp_path / "record.log").read_text()
    # reliable streams complete; a best-effort stream may lose samples in DDS itself when
    # the machine is starved (the recorder's queue is not the bottleneck): at most 5 %
    # (none is bench record's target)
    assert r["lost_reliable"] == 0, r["topics"]
    assert all(v["lost"] <= 0.05 * v["published"] for v in r["topics"].values()), r["topics"]


def test_duration_ends_the_recording_with_a_complete_bag(tmp_path: Path) -> None:
    env = _env()
    bag = tmp_path / "bag"
    pub = start_load_pub(env, tmp_path / "pub.json", duration=30.0, factor=1.0)
    r = subprocess.run([str(BIN / "record"), "--output", str(bag), "--cmd-vel-twist", "--duration", "3"], env=env,
                       capture_output=True, text=True, timeout=60)
    pub.terminate()
    pub.wait(20)
    # the end of --duration is a stop like SIGINT: exit 0, the bag closed (readable without
    # repair), and no exception reported by the executor on the way
    assert r.returncode == 0 and "FATAL" not in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("record: "), r.stderr
    got = recorded(bag)
    assert len(got.get("/odom", set())) > 50, {t: len(v) for t, v in got.items()}
