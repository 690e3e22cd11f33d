"""``accompany bench report``: docs/results.md and the ablation rows of docs/design.md
rendered from saved bench JSON (test/data/report/, trimmed records of real runs), and one
line with exit 2 for a missing or broken record. The full report is never run here."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from accompany_ros import cli
from accompany_ros.bench import doc_figures
from accompany_ros.bench.doc_figures import BEGIN_MARK, BENCH_NAMES, END_MARK, Bench

FIXTURES = Path(__file__).resolve().parent / "data" / "report"


@pytest.fixture
def saved(tmp_path: Path) -> Path:
    out = tmp_path / "results"
    shutil.copytree(FIXTURES, out)
    return out


def test_results_md_has_every_table_with_its_command_commit_and_machine() -> None:
    text = doc_figures.render_results(doc_figures.load_all(FIXTURES))
    for heading in ("## The control step", "## Table 3: following", "## Table 4: avoidance", "## Sensing faults",
                    "## Real walks", "## Everyday places"):
        assert heading in text
    for name in BENCH_NAMES:  # each table names the command that made it
        rec = json.loads((FIXTURES / f"{name}.json").read_text())
        assert f"`{rec['command']}`" in text, name
        assert f"commit {rec['commit']}" in text
    assert "`accompany bench table4 --trials 4 --seed 1 --literal --paper --workers 1 --json`" in text
    assert "| straight | admittance |" in text and "| bd_literal |" in text and "| bd_tuned |" in text
    assert "`bench step` p50" in text and " cores, " in text
    assert "| admittance+bd |" in text
    for word in ("session", "this box", "before the", "was "):
        assert word not in text.lower(), word


def test_the_report_runs_the_commands_the_docs_quote(tmp_path: Path) -> None:
    argv = {b.name: " ".join(doc_figures.bench_argv(b, tmp_path / "peds", 2)) for b in doc_figures.BENCHES}
    assert argv["table4"] == "table4 --trials 200 --seed 1 --literal --paper --workers 2 --json"
    assert argv["table3"] == "table3 --paper --workers 2 --json"
    assert argv["step"] == "step --json"
    assert argv["table4-seed1234"].startswith("table4 --trials 300 --seed 1234 --tuned --literal")
    assert argv["suite"].startswith("suite --data ") and argv["suite"].split()[2].endswith("peds")
    for sensing in ("truth", "vicon"):
        walk = argv[f"walks-{sensing}"].split()
        assert walk[:3] == ["walks", "--sensing", sensing]
        assert [Path(f).name for f in walk[walk.index("--files") + 1:][:2]] == ["biwi_hotel.txt", "crowds_zara01.txt"]


def test_skipped_bench_says_so(saved: Path) -> None:
    rec = json.loads((saved / "suite.json").read_text())
    (saved / "suite.json").write_text(json.dumps({"bench": "suite", "command": rec["command"], "date": rec["date"],
                                                  "commit": rec["commit"], "machine": rec["machine"],
                                                  "skipped": "the pedestrian data (x) is missing"}))
    text = doc_figures.render_results(doc_figures.load_all(saved))
    assert "Not measured: the pedestrian data (x) is missing." in text


def test_write_from_saved_json(saved: Path, tmp_path: Path) -> None:
    docs = tmp_path / "docs"
    docs.mkdir()
    assert cli.main(["bench", "report", "--from", str(saved), "--write", "--docs", str(docs)]) == 0
    assert (docs / "results.md").read_text().startswith("# Results")


@pytest.mark.parametrize("damage", ["missing", "broken", "no_result"])
def test_missing_or_broken_json_is_one_line_and_exit_2(saved: Path, tmp_path: Path, damage: str,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    target = saved / "table4.json"
    if damage == "missing":
        target.unlink()
    elif damage == "broken":
        target.write_text('{"command": "accompany bench table4"')
    else:
        target.write_text(json.dumps({"command": "accompany bench table4"}))
    assert cli.main(["bench", "report", "--from", str(saved), "--write", "--docs", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "table4.json" in err[0] and err[0].startswith("accompany: ")
    assert not (tmp_path / "results.md").exists()


def test_unknown_bench_name_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["bench", "report", "--only", "table9", "--from", str(FIXTURES)]) == 2
    assert "unknown bench 'table9'" in capsys.readouterr().err


def test_ablation_rows_spliced_between_the_markers(saved: Path, tmp_path: Path) -> None:
    rows = [{"name": "closing_cap", "switch": "rules.closing_cap", "off": False, "default": True, "stage": "shape"},
            {"name": "path_chord", "switch": "estimator.direction_window", "off": 0.0, "default": 0.8,
             "stage": "estimator"},
            {"name": "arc_cap", "switch": "rules.arc_cap", "off": False, "default": True, "stage": "shape"}]
    section = doc_figures.render_ablations(saved / "ablations", rows)
    assert "| none (shipped) |" in section and "| `closing_cap` | `rules.closing_cap=false` |" in section
    assert "Measured rows: closing_cap, path_chord." in section
    # an estimator rule: the walks through VICON, the truth benches' cells as shipped
    chord = next(line for line in section.splitlines() if line.startswith("| `path_chord` |"))
    assert "`estimator.direction_window=0.0`" in chord and chord.count(doc_figures.AS_SHIPPED) == 4
    assert chord.split(" | ")[-1].rstrip(" |") != "-"
    assert "Not measured yet" in section and "arc_cap" in section
    assert "`accompany bench table4 --trials 50 --seed 1" in section
    doc = f"# Design\n\n{BEGIN_MARK}\nold rows\n{END_MARK}\n\n## After\n"
    out = doc_figures.splice(doc, section, "design.md")
    assert "old rows" not in out and out.endswith(f"{END_MARK}\n\n## After\n") and "| none (shipped) |" in out
    with pytest.raises(doc_figures.ReportError, match="no ablation markers"):
        doc_figures.splice("# Design\n", section, "design.md")


def test_each_rule_is_switched_from_its_shipped_value_and_sensed_rules_skip_the_truth_benches() -> None:
    anticipate = {"name": "anticipate", "switch": "rules.anticipate", "off": False, "default": False, "stage": "shape"}
    chord = {"name": "path_chord", "switch": "estimator.direction_window", "off": 0.0, "default": 0.8,
             "stage": "estimator"}
    assert doc_figures.ablation_set(anticipate) == ("`anticipate` on", "rules.anticipate=true")
    assert doc_figures.ablation_set(chord) == ("`path_chord`", "estimator.direction_window=0.0")
    data = Path("peds")
    assert list(doc_figures.ablation_commands(["x=1"], data, 1, truth=False)) == ["walks_vicon"]
    full = doc_figures.ablation_commands(["x=1"], data, 1)
    assert list(full) == ["table3", "table4", "walks_truth", "walks_vicon"]
    assert all(argv[argv.index("--set") + 1] == "x=1" for argv in full.values())


def test_missing_shipped_ablation_is_a_report_error(saved: Path) -> None:
    (saved / "ablations" / "shipped.json").unlink()
    with pytest.raises(doc_figures.ReportError, match="shipped.json: missing"):
        doc_figures.render_ablations(saved / "ablations", [])


def test_a_cheap_bench_runs_as_its_own_process_and_is_saved(tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(doc_figures, "BENCHES", (
        Bench("step", ("step", "--steps", "50"), workers=False),
        Bench("suite", ("suite", "--data", "{data}"), needs_data=True)))
    saved = doc_figures.run_benches(["step", "suite"], tmp_path, tmp_path / "no-data", workers=1)
    assert [p.name for p in saved] == ["step.json", "suite.json"]
    rec = doc_figures.load_record(tmp_path / "step.json")
    assert rec["command"] == "accompany bench step --steps 50 --json"
    assert rec["result"]["steps"] == 50 and rec["result"]["us_per_step"]["p50"] > 0
    assert rec["machine"]["cores"] >= 1 and rec["machine"]["step_p50_us"] > 0 and rec["commit"]
    skipped = doc_figures.load_record(tmp_path / "suite.json")
    assert "no-data" in skipped["skipped"] and "missing" in skipped["skipped"]
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically, nothing left behind


def test_a_failing_bench_is_one_line() -> None:
    with pytest.raises(doc_figures.ReportError, match=r"exited 2: accompany: --trials must be at least 1"):
        doc_figures.run_bench(["table4", "--trials", "0", "--json"])


def test_cpu_model_from_proc_cpuinfo(tmp_path: Path) -> None:
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: Example CPU @ 2.0GHz\n")
    assert doc_figures.cpu_model(info) == "Example CPU @ 2.0GHz"
    assert doc_figures.cpu_model(tmp_path / "none") == "unknown CPU"
