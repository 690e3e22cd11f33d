"""``accompany sweep --scheduler`` (and ``accompany eval --scheduler``) on a real local
Dask cluster: a scheduler and two workers started as processes on loopback. The same rows
as the local pool; a worker killed mid-sweep loses no point and duplicates none."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from accompany_ros.bench import sweep as sw

pytestmark = pytest.mark.graph  # starts processes

BIN = Path(sys.executable).parent
SPEC = {"scenarios": ["straight_left", "straight_right"], "params": {"admittance.k_xy": [0.5, 1.0]},
        "seeds": [0, 1, 2], "sensor": "vicon", "duration": 10.0}  # 2 x 2 x 3 = 12 points
START_TIMEOUT = 40.0  # s for the scheduler and the workers under load


def _start(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    # own session: the worker and its nanny are one process group, killed together
    return subprocess.Popen(args, stdout=log.open("wb"), stderr=subprocess.STDOUT, start_new_session=True)


def _stop(p: subprocess.Popen[bytes], sig: int = signal.SIGTERM) -> None:
    if p.poll() is None:
        os.killpg(p.pid, sig)
    try:
        p.wait(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(timeout=5)


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    from distributed import Client

    sched_file = tmp_path / "scheduler.json"
    procs = [_start([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(sched_file)], tmp_path / "scheduler.log")]
    try:
        end = time.monotonic() + START_TIMEOUT
        while not sched_file.is_file() and time.monotonic() < end:
            time.sleep(0.2)
        assert sched_file.is_file(), (tmp_path / "scheduler.log").read_text()
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        workers = [_start([str(BIN / "dask"), "worker", address, "--host", "127.0.0.1", "--nworkers", "1",
                           "--nthreads", "1", "--no-dashboard", "--name", f"w{i}"], tmp_path / f"worker{i}.log")
                   for i in range(2)]
        procs += workers
        with Client(address, timeout=START_TIMEOUT, set_as_default=False) as c:
            c.wait_for_workers(2, timeout=START_TIMEOUT)
        yield address, workers
    finally:
        for p in reversed(procs):
            _stop(p)


def test_sweep_on_dask_matches_the_local_pool_and_survives_a_killed_worker(
        tmp_path: Path, cluster: tuple[str, list[subprocess.Popen[bytes]]]) -> None:
    from distributed import Client

    address, workers = cluster

    def finished(dask_scheduler: object) -> int:  # nested: pickled by value, the scheduler cannot import tests
        tasks = getattr(dask_scheduler, "tasks", {})
        return sum(1 for k, ts in tasks.items() if str(k).startswith("accompany-sweep-") and ts.state == "memory")

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SPEC))
    local = subprocess.run([str(BIN / "accompany"), "sweep", str(spec), "--json", "--workers", "2"],
                           capture_output=True, timeout=300)
    assert local.returncode == 0, local.stderr.decode()
    local_rows = json.loads(local.stdout)["rows"]
    assert len(local_rows) == 12

    # the bag evaluator on the same cluster: the workers open the (absolute) paths themselves
    from accompany_ros.evaluate.synth import long_run, our_topics, write_bag

    fleet = tmp_path / "fleet"
    fleet.mkdir()
    for i in range(3):
        tc, robot, person, cmd, tp, tr = long_run(8.0 + 4.0 * i)
        write_bag(fleet / f"run{i}", our_topics(tc, robot, person, cmd, person_t=tp, robot_t=tr))
    evals = [subprocess.run([str(BIN / "accompany"), "eval", str(fleet), "--json", *extra], capture_output=True,
                            timeout=300) for extra in ([], ["--scheduler", address])]
    assert [e.returncode for e in evals] == [0, 0], evals[1].stderr.decode()
    assert json.loads(evals[0].stdout) == json.loads(evals[1].stdout)

    out = tmp_path / "out"
    proc = subprocess.Popen([str(BIN / "accompany"), "sweep", str(spec), "--json", "--out", str(out),
                             "--scheduler", address], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    killed_at = None
    with Client(address, timeout=START_TIMEOUT, set_as_default=False) as watch:
        w0 = next(a for a, w in watch.scheduler_info()["workers"].items() if w["name"] == "w0")
        end = time.monotonic() + 120.0
        while proc.poll() is None and time.monotonic() < end:
            n = watch.run_on_scheduler(finished)
            busy = [k for k in watch.processing().get(w0, ()) if str(k).startswith("accompany-sweep-")]
            if n >= 2 and busy:
                killed_at = n
                _stop(workers[0], signal.SIGKILL)  # mid-sweep: its running point must be redone elsewhere
                break
            time.sleep(0.1)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr.decode()
    assert killed_at is not None and killed_at < 12, "the worker was not killed mid-sweep"
    doc = json.loads(stdout)
    assert doc["points"] == 12
    assert doc["rows"] == local_rows  # the same rows, in the same order, as the local pool
    # every point exactly once on disk too
    import pyarrow.parquet as pq

    ids = [r["id"] for f in sorted(out.glob("part-*.parquet")) for r in pq.read_table(f).to_pylist()]
    assert sorted(ids) == sorted(r["id"] for r in local_rows)
    assert (out / sw.PLOT_NAME).is_file()
