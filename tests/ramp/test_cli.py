"""The `ramp-lite tasks`, `retrieve` and `import-codebase` commands through the real entry point."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from gcmp.errors import run_cli
from ramp_lite.cli import build_parser, main

ROBOMP2 = Path(__file__).parent / "data" / "robomp2_codebase.json"
ROOT = Path(__file__).resolve().parents[2]


def test_retrieve_json(capsys, encoder):
    assert main(["retrieve", "Hey robot, would you mind turning the blue heart by 90 degrees?", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 5
    assert {"id", "task", "instruction", "score"} <= set(rows[0])
    assert [r["score"] for r in rows] == sorted((r["score"] for r in rows), reverse=True)
    assert rows[0]["task"] == "rotate" and sum(r["chosen"] for r in rows) == 2


@pytest.mark.parametrize("retriever", ["bm25", "sbert"])
def test_retrieve_text_with_options(capsys, encoder, retriever):
    argv = ["retrieve", "put all objects with the same color as the red block into the box",
            "--retriever", retriever, "--K", "4", "--k", "1", "--lam", "0.5"]
    assert main(argv) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "rewritten: put all objects with the same color as the red block into the box"
    assert len([line for line in out if line[:1] in "* "]) == 4
    assert "same_color" in out[1] and out[1].startswith("*")


def test_json_stdout_holds_only_json(capsys, monkeypatch, encoder):
    """Whatever a library prints while the command runs goes to stderr (transformers prints a banner
    on stdout when WANDB_MODE=offline)."""
    import ramp_lite.codebase

    real = ramp_lite.codebase.load_codebase

    def noisy(path=None):
        print("[INFO] Running in WANDB offline mode")
        return real(path)

    monkeypatch.setattr(ramp_lite.codebase, "load_codebase", noisy)
    assert main(["retrieve", "put the red block into the green bowl", "--json", "--retriever", "sbert"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)[0]["id"] == "visual_manipulation_box"
    assert "WANDB offline mode" in captured.err


def test_retrieve_queries_file(tmp_path, capsys, encoder):
    queries = tmp_path / "q.jsonl"
    queries.write_text('{"instruction": "put the red block into the green bowl", "task": "visual_manipulation"}\n'
                       '\n{"instruction": "Rotate the blue star 45 degrees.", "task": "knowledge"}\n'
                       '{"instruction": "stack the red block on top of the green block"}\n')
    assert main(["retrieve", "--queries", str(queries), "--json", "--no-rerank"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert len(lines) == 4 and lines[0]["top1"] is True and lines[1]["top1"] is False
    assert lines[1]["ranked"][0]["task"] == "rotate" and "task" not in lines[2]
    assert lines[3] == {"summary": {"queries": 3, "labelled": 2, "k": 2, "top1_accuracy": 0.5, "recall_at_k": 0.5}}
    assert main(["retrieve", "--queries", str(queries), "--no-rerank"]) == 0
    assert "2 labelled queries: top-1 task accuracy 50.0%, recall@2 50.0%" in capsys.readouterr().out


def test_retrieve_bad_input_is_one_line_error(capsys, tmp_path):
    assert run_cli(main, ["retrieve", "x", "--K", "2", "--k", "3"]) == 2
    assert capsys.readouterr().err.strip() == "error: config key 'k': must be between 1 and K=2, got 3"
    assert run_cli(main, ["retrieve", "   ", "--no-rerank"]) == 2
    assert capsys.readouterr().err.strip() == "error: retrieve: the instruction is empty"
    assert run_cli(main, ["retrieve", "--no-rerank"]) == 2
    assert "give an instruction or --queries" in capsys.readouterr().err
    bad = tmp_path / "q.jsonl"
    bad.write_text('{"instruction": "ok"}\n{"task": "rotate"}\n')
    assert run_cli(main, ["retrieve", "--queries", str(bad), "--no-rerank"]) == 2
    assert capsys.readouterr().err.strip() == f"error: {bad}:2: expected an object with a non-empty string 'instruction'"


def test_retrieve_with_tfidf_imports_no_model_library():
    """`retrieve` with TF-IDF and no reranker starts without torch, transformers or scikit-learn."""
    code = ("import sys; from ramp_lite.cli import main; main(['retrieve', 'put the red block into the green bowl', "
            "'--no-rerank']); heavy = [m for m in ('torch', 'transformers', 'sklearn', 'sentence_transformers') "
            "if m in sys.modules]; assert not heavy, heavy")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stderr
    assert "visual_manipulation_box" in done.stdout.splitlines()[1]


def test_retrieve_from_a_robomp2_codebase(capsys):
    assert main(["retrieve", "Put red block into green bowl.", "--codebase", str(ROBOMP2), "--no-rerank", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows[0]["id"] == "robomp2_00_put_the_object1_into_the_object2" and len(rows) == 3


def test_import_codebase_writes_programs_and_lists_unsupported(tmp_path, capsys):
    out = tmp_path / "programs.yaml"
    assert main(["import-codebase", str(ROBOMP2), "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["entries"] == 6 and summary["programs"] == 3
    reasons = {u["index"]: u["reason"] for u in summary["unsupported"]}
    assert reasons == {3: "calls GetAllSameTextureObjects, MultiPPWithSame, which this API does not have",
                       4: "calls OpenDrawer, which this API does not have",
                       5: "calls CloseObject, GoToObject, OpenObject, PickupObject, which this API does not have"}
    assert main(["retrieve", "rotate the blue star 30 degrees", "--codebase", str(out), "--no-rerank", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["id"] == "robomp2_01_rotate_the_dragged_obj_angle_degrees"
    assert main(["import-codebase", str(ROBOMP2), "--out", str(out)]) == 0
    assert "unsupported: 'Open the {drawer} and put the {object1} inside': calls OpenDrawer" in capsys.readouterr().out


@pytest.mark.parametrize("text, message", [
    ('[{"instruction": "x", "template": [], ', "corrupt RoboMP2 codebase"),
    ('{"instruction": "x"}', "expected a non-empty JSON list"),
    ('[{"instruction": "Put the {a} away.", "annotation": ""}]', "entry 0: missing ['template']"),
    ('[{"instruction": "Put the {a} away.", "template": 3, "annotation": ""}]', "entry 0: 'template' must be"),
])
def test_malformed_robomp2_codebase_is_one_line_error(tmp_path, capsys, text, message):
    path = tmp_path / "codebase.json"
    path.write_text(text)
    for argv in (["import-codebase", str(path), "--out", str(tmp_path / "o.yaml")],
                 ["retrieve", "x", "--codebase", str(path), "--no-rerank"]):
        assert run_cli(main, argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and str(path) in err and message in err and "\n" not in err


def test_tasks_json(capsys):
    assert main(["tasks", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    names = {r["name"] for r in rows}
    assert {"visual_manipulation", "rotate", "spatial", "knowledge"} <= names
    assert all(r["templates"] and r["description"] for r in rows)


def test_tasks_missing_file(capsys, tmp_path):
    assert run_cli(main, ["tasks", "--tasks", str(tmp_path / "none.yaml")]) == 2
    assert "task suite not found" in capsys.readouterr().err


def test_subcommands_are_registered():
    choices = build_parser()._subparsers._group_actions[0].choices
    assert {"tasks", "retrieve", "import-codebase", "exec", "run", "ablate", "perceive"} <= set(choices)
