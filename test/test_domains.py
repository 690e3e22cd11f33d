"""ROS domains of its own for every test process (test/conftest.py) and every graph
(bench.graph.pick_domain): no two graphs of one process, and no two test processes on
one machine, meet on a domain or on the ports that derive from it."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from accompany_ros.bench.graph import GraphError, graph_env, pick_domain

LOCKS = Path(tempfile.gettempdir()) / "accompany_ros-domains"


def _block() -> tuple[int, int, int]:
    """(ROS_DOMAIN_ID, lo, hi) of this test process."""
    lo, _, hi = os.environ["ACCOMPANY_DOMAINS"].partition("-")
    return int(os.environ["ROS_DOMAIN_ID"]), int(lo), int(hi)


def test_every_graph_of_a_process_gets_the_next_domain_of_its_range(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ACCOMPANY_DOMAINS", "150-159")
    ids = [pick_domain() for _ in range(10)]
    assert sorted(ids) == list(range(150, 160))  # each once before one comes round again
    assert pick_domain() == ids[0]
    for bad in ("150-300", "fifty", "20-10"):
        monkeypatch.setenv("ACCOMPANY_DOMAINS", bad)
        with pytest.raises(GraphError, match="ACCOMPANY_DOMAINS"):
            pick_domain()


def test_this_process_holds_a_block_no_other_process_can_take() -> None:
    own, lo, hi = _block()
    assert own == lo - 1 and hi - lo >= 2  # the default domain, then the graphs' range
    assert lo <= pick_domain() <= hi
    assert graph_env()["ROS_DOMAIN_ID"] == str(own)  # a bench without a domain of its own joins the default
    probe = (
        "import fcntl, os, sys\n"
        "taken = []\n"
        "for i in range(int(sys.argv[2]), int(sys.argv[3]) + 1):\n"
        "    fd = os.open(os.path.join(sys.argv[1], f'{i}.lock'), os.O_RDWR | os.O_CREAT)\n"
        "    try:\n"
        "        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)\n"
        "        taken.append(i)\n"
        "    except OSError:\n"
        "        pass\n"
        "print(taken)\n")
    r = subprocess.run([sys.executable, "-c", probe, str(LOCKS), str(own), str(hi)], capture_output=True, text=True,
                       timeout=30, check=True)
    assert r.stdout.strip() == "[]", r.stdout  # another process gets none of them
