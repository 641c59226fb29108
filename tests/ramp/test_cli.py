"""The `ramp-lite tasks` and `ramp-lite retrieve` commands through the real entry point."""

from __future__ import annotations

import json

import pytest

from gcmp.errors import run_cli
from ramp_lite.cli import build_parser, main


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


def test_retrieve_bad_option_is_one_line_error(capsys):
    assert run_cli(main, ["retrieve", "x", "--K", "2", "--k", "3"]) == 2
    assert capsys.readouterr().err.strip() == "error: config key 'k': must be between 1 and K=2, got 3"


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
    assert {"tasks", "retrieve", "exec", "run", "ablate", "perceive"} <= set(choices)
