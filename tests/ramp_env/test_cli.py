"""`ramp-lite exec` and `ramp-lite run` through the real CLI entry point."""

from __future__ import annotations

import json


from ramp_lite import cli


def test_exec_prints_success_and_error(tmp_path, capsys, suite):
    episode = suite.episode("visual_manipulation", 2)
    program = tmp_path / "prog.py"
    program.write_text(f'pick_place(detect("the {episode.slots["obj"]}")[0], '
                       f'detect("the {episode.slots["container"]}")[0])\n')
    assert cli.main(["exec", "--program", str(program), "--task", "visual_manipulation", "--seed", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["success"] is True and out["error"] is None and out["api_calls"] == 3

    program.write_text("import os\n")
    cli.main(["exec", "--program", str(program), "--task", "visual_manipulation", "--seed", "2"])
    out = json.loads(capsys.readouterr().out)
    assert out["success"] is False and "imports are not allowed" in out["error"]


def test_exec_errors_are_one_line(tmp_path, capsys):
    code = cli.run_cli(cli.main, ["exec", "--program", str(tmp_path / "missing.py"), "--task", "rotate"])
    assert code == 2 and "program file not found" in capsys.readouterr().err
    (tmp_path / "p.py").write_text("x = 1\n")
    code = cli.run_cli(cli.main, ["exec", "--program", str(tmp_path / "p.py"), "--task", "no_such_task"])
    assert code == 2 and "unknown task 'no_such_task'" in capsys.readouterr().err


def test_run_writes_results(tmp_path):
    out = tmp_path / "run"
    assert cli.main(["run", "--perceptor", "oracle", "--generator", "template", "--episodes", "1",
                     "--only", "visual_manipulation,knowledge", "--out", str(out)]) == 0
    data = json.loads((out / "results.json").read_text())
    assert set(data["summary"]) == {"plain", "enriched"}
    assert set(data["summary"]["plain"]["tasks"]) == {"visual_manipulation", "knowledge"}
    assert len(data["episodes"]) == 4 and data["config"]["perceptor"] == "oracle"
    md = (out / "results.md").read_text()
    assert "| visual_manipulation |" in md and "average" in md and "Failure reasons" in md
