"""The equal tuning budget (bench/tune.py): same search for every method, winners
written as a controller overlay and read back as Table 4 rows."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from accompany_ros.bench.table4_rows import tuned_rows
from accompany_ros.bench.tune import SPACES, candidates, with_gains, write_tuned
from accompany_ros.core.config import default_config
from accompany_ros.core.errors import UsageError


def test_every_method_gets_the_same_search() -> None:
    cfg = default_config()
    drawn = {m: candidates(cfg, m, 8, 0) for m in SPACES}
    for m, cands in drawn.items():
        assert len(cands) == 8 and len(SPACES[m]) == 4  # same number of candidates and of gains
        shipped = getattr(cfg, {"bd": "bd", "apf": "apf", "vsm": "vsm_avoid"}[m])
        assert cands[0] == {k: getattr(shipped, k) for k in SPACES[m]}  # the shipped gains compete too
        for c in cands[1:]:
            for k, (lo, hi, _) in SPACES[m].items():
                assert lo - 1e-3 <= c[k] <= hi + 1e-3
        assert candidates(cfg, m, 8, 0) == cands  # seeded: the same draws every time
        assert candidates(cfg, m, 8, 1) != cands


def test_generic_help_and_written_gains_round_trip(tmp_path: Path) -> None:
    cfg = default_config()
    assert with_gains(cfg, "apf", {"eta": 0.5}).apf.committed_side
    assert with_gains(cfg, "vsm", {"k_spring": 2.0}).vsm_avoid.committed_side
    assert not cfg.apf.committed_side and not cfg.vsm_avoid.committed_side  # the shipped rows stay literal
    res = {"candidates": 8, "train_trials": 20, "train_seed": 0, "methods": {
        "bd": {"best": 3, "gains": {"k0": 80.0, "c1": 0.5, "c2": 0.2, "d_s": 1.2}, "train_p_fail": 0.0},
        "apf": {"best": 1, "gains": {"eta": 0.7, "d0": 1.1, "k_v": 0.9, "k_w": 3.0}, "train_p_fail": 0.05},
        "vsm": {"best": 0, "gains": {"k_spring": 3.0, "d_s": 1.5, "k_v": 1.0, "k_w": 4.0}, "train_p_fail": 0.1}}}
    path = tmp_path / "tuned.yaml"
    write_tuned(res, path)
    rows = tuned_rows(cfg, path)
    assert set(rows) == {"bd_tuned", "apf_tuned", "vsm_tuned"}
    assert rows["bd_tuned"].bd.k0 == 80.0 and rows["bd_tuned"].avoidance == "bd"
    assert rows["apf_tuned"].apf.eta == 0.7 and rows["apf_tuned"].apf.committed_side
    assert rows["vsm_tuned"].vsm_avoid.committed_side and rows["vsm_tuned"].avoidance == "vsm"
    with pytest.raises(UsageError):
        tuned_rows(cfg, tmp_path / "missing.yaml")


@pytest.mark.slow
def test_literal_rows_take_away_exactly_the_generic_help() -> None:
    from accompany_ros.bench.table4_rows import LITERAL_INFLUENCE, literal_rows
    from accompany_ros.bench.tables import table4

    cfg = default_config()
    rows = literal_rows(cfg)
    assert set(rows) == {"bd_literal", "apf_literal", "vsm_literal"}
    for name, c in rows.items():
        assert c.avoidance == name.split("_")[0] and c.method == "admittance"
        assert c.target_margin == 0.0 and not c.formation.enabled
        assert c.admittance == cfg.admittance and c.inner == cfg.inner  # following untouched
    assert rows["bd_literal"].bd.d_s == rows["apf_literal"].apf.d0 == rows["vsm_literal"].vsm_avoid.d_s \
        == LITERAL_INFLUENCE
    # the rows run through table4 beside the shipped one (the CLI's --literal)
    res = table4(cfg, 2, 1, 1, False, rows={"bd": dataclasses.replace(cfg, avoidance="bd"),
                                           "bd_literal": rows["bd_literal"]})
    assert set(res["methods"]) == {"bd", "bd_literal"}
    assert all(0.0 <= m["p_fail"] <= 1.0 for m in res["methods"].values())
