"""`gcmp quickstart --smoke` through the real CLI: every stage, every artefact of the report, resumability."""

from __future__ import annotations

import json

import pytest

from gcmp.errors import run_cli
from gcmp.quickstart import STAGES, main


@pytest.mark.slow
def test_smoke_quickstart_writes_the_whole_report(tmp_path, capsys):
    out = tmp_path / "qs"
    assert run_cli(main, ["quickstart", "--smoke", "--out", str(out)]) == 0
    for stage in STAGES:
        assert (out / ".stages" / f"{stage}.json").is_file(), stage
    for path in ["report.html", "report.md", "training.png", "data/preview.png", "data/README.md",
                 "train/final/config.json", "eval/gcmp-metrics.json", "eval/name-only-metrics.json",
                 "eval/report/report.html", "eval/report/bars.png", "ramp/oracle/results.json",
                 "ramp/gcmp/results.json", "ramp/name-only/results.json", "ramp/ablate/ablation.md",
                 "ramp/perceive/gcmp/perception.json", "ramp/perceive/name-only/perception.json"]:
        assert (out / path).is_file(), path
    page = (out / "report.html").read_text()
    for heading in ["Dataset", "Training", "Perception", "Simple perception", "End-to-end task success",
                    "Perception on the task suite's own queries", "Levels (layout of the paper", "Planner ablations",
                    "Provenance"]:
        assert heading in page, heading
    assert page.count("<table>") >= 7
    metrics = json.loads((out / "eval" / "gcmp-metrics.json").read_text())
    assert metrics["overall"]["n_expressions"] > 0 and set(metrics["by_split"]) >= {"test"}

    capsys.readouterr()
    assert run_cli(main, ["quickstart", "--smoke", "--out", str(out)]) == 0  # finished stages are reused
    assert capsys.readouterr().out.count("done before") == len(STAGES)
    assert run_cli(main, ["quickstart", "--smoke", "--out", str(out), "ramp_episodes=2"]) == 2  # another config
