"""`ramp-lite exec` and `ramp-lite run` through the real CLI entry point."""

from __future__ import annotations

import json

import pytest

from ramp_lite import cli


def test_exec_prints_success_and_error(tmp_path, capsys, suite):
    episode = suite.episode("visual_manipulation", 2)
    program = tmp_path / "prog.py"
    program.write_text(f'pick_place(detect("the {episode.slots["obj"]}")[0], '
                       f'detect("the {episode.slots["container"]}")[0])\n')
    assert cli.main(["exec", "--program", str(program), "--task", "visual_manipulation", "--seed", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["success"] is True and out["error"] is None and out["api_calls"] == 3

    program.write_text("import os\n")  # a failed episode exits with 1
    assert cli.main(["exec", "--program", str(program), "--task", "visual_manipulation", "--seed", "2"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["success"] is False and "imports are not allowed" in out["error"]


def test_exec_errors_are_one_line(tmp_path, capsys):
    code = cli.run_cli(cli.main, ["exec", "--program", str(tmp_path / "missing.py"), "--task", "rotate"])
    assert code == 2 and "program file not found" in capsys.readouterr().err
    (tmp_path / "p.py").write_text("x = 1\n")
    code = cli.run_cli(cli.main, ["exec", "--program", str(tmp_path / "p.py"), "--task", "no_such_task"])
    assert code == 2 and "unknown task 'no_such_task'" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "perceive"])
def test_a_negative_snap_is_one_line_before_anything_runs(tmp_path, capsys, command):
    out = tmp_path / "o"
    code = cli.run_cli(cli.main, [command, "--perceptor", "oracle", "--snap", "-1", "--episodes", "1", "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "--snap must be at least 0, got -1" in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_run_writes_results(tmp_path):
    out = tmp_path / "run"
    assert cli.main(["run", "--perceptor", "oracle", "--generator", "template", "--episodes", "1", "--replan", "1",
                     "--level", "L1",
                     "--only", "visual_manipulation,knowledge", "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    assert set(data["summary"]) == {"plain", "enriched"}
    plain = data["summary"]["plain"]
    assert set(plain["tasks"]) == {"visual_manipulation", "knowledge"}
    assert plain["retrieval_top1"] == plain["retrieval_recall"] == 1.0 and plain["attempts"] >= 1
    assert len(data["episodes"]) == 4 and data["config"]["perceptor"] == "oracle" and data["config"]["replan"] == 1
    assert data["config"]["snap"] is None  # only a gcmp perceptor moves its points
    assert all(e["retrieval_top1"] is True and e["attempts"] >= 1 for e in data["episodes"])
    md = (out / "results.md").read_text()
    assert "| visual_manipulation |" in md and "average" in md and "Failure reasons" in md
    assert "| retrieval top-1 task accuracy | 100.0 | 100.0 |" in md and "| retrieval recall@k |" in md


def test_perceive_scores_the_perceptor_alone(tmp_path, capsys):
    """`ramp-lite perceive`: the oracle answers every query of the planned programs; the closed-vocabulary
    perceptor gets the names right and misses relations ("the cube left of the cup")."""
    scores = {}
    for perceptor in ("oracle", "name-only"):
        out = tmp_path / perceptor
        assert cli.main(["perceive", "--perceptor", perceptor, "--episodes", "3", "--variants", "plain",
                         "--only", "visual_manipulation,spatial", "--out", str(out)]) == 0
        data = json.loads((out / "perception.json").read_text())
        assert data["config"]["perceptor"] == perceptor and "perception.json" in capsys.readouterr().out
        assert "| **all** |" in (out / "perception.md").read_text()
        scores[perceptor] = {task: (r["hits"], r["answerable"]) for task, r in data["tasks"].items()}
    oracle, names = scores["oracle"], scores["name-only"]
    assert oracle["visual_manipulation"][1] >= 4  # the object and the container of each planned episode
    assert all(hits == n > 0 for hits, n in oracle.values())
    assert names["visual_manipulation"] == oracle["visual_manipulation"]
    hits, n = names["spatial"]
    assert n == oracle["spatial"][1] and hits < n
    # each miss names what was wanted and what the top box was; perception.md tabulates them
    data = json.loads((tmp_path / "name-only" / "perception.json").read_text())
    misses = data["tasks"]["spatial"]["failed"]
    assert len(misses) == n - hits and sum(data["all"]["misses"].values()) == n - hits
    for miss in misses:
        assert miss["kind"] in ("another object", "box on no object", "no answer") and miss["expected"]
        assert miss["got"] not in miss["expected"]  # the name-only box is a true box, of another object
    md = (tmp_path / "name-only" / "perception.md").read_text()
    assert "## Misses" in md and f"| spatial | {misses[0]['seed']} | {misses[0]['query']} |" in md


def test_program_queries_reads_literal_object_queries():
    from ramp_lite.perception_check import program_queries

    code = ('a = detect("the red block")[0]\nb = locate("the bowl")\n'
            'for o in detect_same("shape", "the star"):\n    pick_place(o, b)\nc = detect(name)\n'
            'd = detect("the red block")\n')
    assert program_queries(code) == ["the red block", "the bowl", "the star"]
    assert program_queries("def (") == []
