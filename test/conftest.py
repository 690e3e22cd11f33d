"""What every test process shares: DDS on loopback, ROS domains of its own, and the order
that keeps pytest-xdist's workers busy to the end.

* Every DDS participant the tests start, in this process or as a child, binds to
  loopback only: config/fastdds_localhost.xml (Fast DDS 2.x reads the FASTRTPS_ name).
* Each test process (the one pytest process, or each pytest-xdist worker) holds a block of
  ROS domain ids for its whole life, by an exclusive lock on one file per id, so two
  workers, or two test runs on one machine, never meet on a domain. DDS ports derive from
  the domain id (7400 + 250 * id + small offsets), so the ports are the worker's own too.
  The block's first id is the process's ``ROS_DOMAIN_ID`` (what a bench or node started
  without a domain of its own joins); the rest is ``ACCOMPANY_DOMAINS``, from which
  ``bench.graph.pick_domain`` gives every new graph the next id. A range set in
  ``ACCOMPANY_DOMAINS`` before the run is shared out instead of 1-230.
* Tests that start processes or a DDS graph, and the slow ones, run first: the quick
  ones fill in at the end, so that no worker waits long on the last graph test of another.
"""

from __future__ import annotations

import fcntl
import os
import sys
import tempfile
import time
from pathlib import Path

import pytest

from accompany_ros.bench.graph import MAX_DOMAIN
from accompany_ros.core.params import config_dir

_PROFILE = str(config_dir() / "fastdds_localhost.xml")
for _name in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
    os.environ.setdefault(_name, _PROFILE)

#: domain ids shared out when ACCOMPANY_DOMAINS is not set (Fast DDS forms ports up to 232)
DOMAINS = (1, 230)
#: ids per test process: its ROS_DOMAIN_ID and the graphs it starts before one comes round again
BLOCK = 23
MIN_BLOCK = 4
LOCKS = Path(tempfile.gettempdir()) / "accompany_ros-domains"
#: how long a test process waits for a free block when every one is held by other runs (s)
WAIT_FOR_BLOCK = 600.0

_held: list[int] = []  # the open lock files: closed (released) when the process ends


def _range() -> tuple[int, int]:
    spec = os.environ.get("ACCOMPANY_DOMAINS", "")
    if not spec:
        return DOMAINS
    a, _, b = spec.partition("-")
    lo, hi = int(a), int(b or a)
    if not 0 <= lo <= hi <= MAX_DOMAIN:
        raise pytest.UsageError(f"ACCOMPANY_DOMAINS: expected lo-hi within 0-{MAX_DOMAIN}, got {spec!r}")
    return lo, hi


def _blocks(lo: int, hi: int, workers: int) -> list[range]:
    size = min(BLOCK, (hi - lo + 1) // max(workers, 1))
    if size < MIN_BLOCK:
        raise pytest.UsageError(f"domains {lo}-{hi} are too few for {workers} test processes "
                                f"({MIN_BLOCK} each): widen ACCOMPANY_DOMAINS or run fewer workers")
    return [range(start, start + size) for start in range(lo, hi - size + 2, size)]


def _lock(ids: range) -> list[int] | None:
    """Exclusive locks on every id of ``ids``, or None (and none held) if another holds one."""
    fds: list[int] = []
    for i in ids:
        fd = os.open(LOCKS / f"{i}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            for f in fds:
                os.close(f)
            return None
        fds.append(fd)
    return fds


def claim_domains(workers: int) -> range:
    """A block of domain ids no other test process on this machine holds, held until exit."""
    LOCKS.mkdir(parents=True, exist_ok=True)
    blocks = _blocks(*_range(), workers)
    first = os.getpid() % len(blocks)  # runs started together try different blocks first
    end = time.monotonic() + WAIT_FOR_BLOCK
    said = False
    while True:
        for k in range(len(blocks)):
            block = blocks[(first + k) % len(blocks)]
            fds = _lock(block)
            if fds is not None:
                _held.extend(fds)
                return block
        if time.monotonic() > end:
            raise pytest.UsageError(f"no free block of ROS domains in {LOCKS} after {WAIT_FOR_BLOCK:.0f} s")
        if not said:
            print(f"every block of ROS domains is held by other test runs ({LOCKS}); waiting", file=sys.stderr)
            said = True
        time.sleep(1.0)


def _is_xdist_controller(config: pytest.Config) -> bool:
    """The process that only hands tests to pytest-xdist's workers (it starts no graph)."""
    return not hasattr(config, "workerinput") and bool(getattr(config.option, "numprocesses", None))


def pytest_configure(config: pytest.Config) -> None:
    if _is_xdist_controller(config):
        return
    block = claim_domains(int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
    os.environ["ROS_DOMAIN_ID"] = str(block[0])
    os.environ["ACCOMPANY_DOMAINS"] = f"{block[1]}-{block[-1]}"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    # a stable sort: within each kind the collection order stays
    items.sort(key=lambda item: item.get_closest_marker("graph") is None and item.get_closest_marker("slow") is None)
