"""`ramp-lite compare`: two `ramp-lite run` results paired on their episodes, through the real CLI."""

from __future__ import annotations

import json

from ramp_lite import cli
from ramp_lite.compare import sign_test


def test_compare_pairs_two_runs_on_their_episodes(tmp_path, capsys):
    """The oracle wins the spatial episodes that name-only (no relations) loses: compare counts each
    episode from the two results.json files, tests the discordant ones and says why name-only lost."""
    runs, averages = {}, {}
    for perceptor in ("oracle", "name-only"):
        out = tmp_path / perceptor
        assert cli.main(["run", "--perceptor", perceptor, "--generator", "template", "--episodes", "2",
                         "--level", "L1", "--variants", "plain", "--only", "spatial,visual_manipulation",
                         "--out", str(out)]) == 0
        results = json.loads((out / "results.json").read_text())
        runs[perceptor] = {(e["task"], e["seed"]): e for e in results["episodes"]}
        averages[perceptor] = results["summary"]["plain"]["average"]
    capsys.readouterr()
    assert cli.main(["compare", str(tmp_path / "oracle"), str(tmp_path / "name-only" / "results.json"),
                     "--out", str(tmp_path / "cmp")]) == 0
    printed = capsys.readouterr().out
    report = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert report["runs"] == ["oracle", "name-only"] and list(report["variants"]) == ["plain"]
    plain = report["variants"]["plain"]
    oracle, names = runs["oracle"], runs["name-only"]
    wins = {"both": 0, "only oracle": 0, "only name-only": 0, "neither": 0}
    for key in oracle:
        a, b = oracle[key]["success"], names[key]["success"]
        wins["both" if a and b else "neither" if not (a or b) else "only oracle" if a else "only name-only"] += 1
    assert plain["counts"] == wins and plain["episodes"] == 4
    assert wins["only oracle"] >= 1  # a relation name-only cannot read
    assert plain["p_value"] == sign_test(wins["only oracle"], wins["only name-only"])
    spatial = [oracle[("spatial", s)]["success"] for s in (0, 1)], [names[("spatial", s)]["success"] for s in (0, 1)]
    assert plain["tasks"]["spatial"] == {"episodes": 2, "oracle": sum(spatial[0]) / 2, "name-only": sum(spatial[1]) / 2}
    assert plain["success"] == averages  # averaged over tasks as `ramp-lite run` averages them
    assert plain["difference"] == plain["success"]["oracle"] - plain["success"]["name-only"]
    lost = [d for d in plain["discordant"] if d["won_by"] == "oracle"]
    assert len(lost) == wins["only oracle"]
    for d in lost:  # why the loser lost: its own failure reason and the calls whose answer missed
        episode = names[(d["task"], d["seed"])]
        assert d["loser_reason"] == (episode["reason"] or episode["error"]) and d["loser_reason"]
        assert d["loser_missed"] == [f'{q["call"]}("{q["query"]}")' for q in episode["queries"]
                                     if q["top_hit"] is False or q["complete"] is False]
    md = (tmp_path / "cmp" / "comparison.md").read_text()
    assert md.rstrip("\n") == printed.rstrip("\n")
    c = plain["counts"]
    assert (f"| plain | 4 | {100 * plain['success']['oracle']:.1f} | {100 * plain['success']['name-only']:.1f} | "
            f"{100 * plain['difference']:+.1f} | {c['both']} | {c['only oracle']} | {c['only name-only']} | "
            f"{c['neither']} | {plain['p_value']:.3f} |") in md
    assert f"| plain | {lost[0]['task']} | L1 | {lost[0]['seed']} | A | {lost[0]['loser_reason']} |" in md


def test_sign_test_is_the_exact_binomial():
    assert sign_test(0, 0) == 1.0
    assert sign_test(5, 0) == sign_test(0, 5) == 2 / 32
    assert sign_test(3, 1) == sign_test(1, 3) == 2 * 5 / 16
    assert sign_test(2, 2) == 1.0
    assert sign_test(10, 2) == 2 * (1 + 12 + 66) / 4096


def _results(path, episodes, perceptor="oracle"):
    path.mkdir(parents=True, exist_ok=True)
    rows = [{"task": t, "level": "L1", "seed": s, "variant": "plain", "success": ok, "reason": None, "error": None,
             "queries": []} for t, s, ok in episodes]
    (path / "results.json").write_text(json.dumps({"config": {"perceptor": perceptor}, "episodes": rows}))
    return path


def test_compare_counts_each_level_on_its_own(tmp_path, capsys):
    """VIMA-Bench's levels test different generalization: the discordant episodes per level, each
    with its own sign test, in comparison.json and comparison.md."""
    def rows(path, wins, perceptor):
        path.mkdir(parents=True, exist_ok=True)
        episodes = [{"task": "rotate", "level": level, "seed": s, "variant": "plain", "success": ok, "reason": None,
                     "error": None, "queries": []} for level, s, ok in wins]
        (path / "results.json").write_text(json.dumps({"config": {"perceptor": perceptor}, "episodes": episodes}))
        return path

    seeds = range(6)
    a = rows(tmp_path / "a", [("L1", s, s < 5) for s in seeds] + [("L3", s, s == 0) for s in seeds], "gcmp:x")
    b = rows(tmp_path / "b", [("L1", s, s == 0) for s in seeds] + [("L3", s, s < 3) for s in seeds], "name-only")
    assert cli.main(["compare", str(a), str(b), "--out", str(tmp_path / "cmp")]) == 0
    levels = json.loads((tmp_path / "cmp" / "comparison.json").read_text())["variants"]["plain"]["levels"]
    assert levels == {"L1": {"episodes": 6, "only gcmp:x": 4, "only name-only": 0, "p_value": sign_test(4, 0)},
                      "L3": {"episodes": 6, "only gcmp:x": 0, "only name-only": 2, "p_value": sign_test(0, 2)}}
    md = capsys.readouterr().out
    assert "| plain | L1 | 6 | 4 | 0 | 0.125 |" in md and "| plain | L3 | 6 | 0 | 2 | 0.500 |" in md


def test_compare_bad_input_is_a_one_line_error(tmp_path, capsys):
    a = _results(tmp_path / "a", [("rotate", 0, True), ("rotate", 1, False)])
    b = _results(tmp_path / "b", [("rotate", 0, True)], perceptor="name-only")
    code = cli.run_cli(cli.main, ["compare", str(a), str(b), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "the runs played different episodes: 1 only in oracle, 0 only in name-only" in err
    assert "(first: rotate L1 seed 1 plain)" in err and not (tmp_path / "out").exists()

    code = cli.run_cli(cli.main, ["compare", str(a), str(tmp_path / "missing")])
    assert code == 2 and f"no ramp-lite run results at {tmp_path / 'missing'}" in capsys.readouterr().err
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "results.json").write_text("{not json")
    code = cli.run_cli(cli.main, ["compare", str(a), str(tmp_path / "bad")])
    assert code == 2 and "is not a readable JSON file" in capsys.readouterr().err
    code = cli.run_cli(cli.main, ["compare", str(a), str(a), "--names", "x"])
    assert code == 2 and "--names takes two names" in capsys.readouterr().err
    code = cli.run_cli(cli.main, ["compare", str(a), str(a), "--names", "x,x"])
    assert code == 2 and "need different names" in capsys.readouterr().err

    broken = _results(tmp_path / "broken", [("rotate", 0, True), ("rotate", 1, None)])
    code = cli.run_cli(cli.main, ["compare", str(a), str(broken)])
    assert code == 2 and "episode rotate L1 seed 1 plain has no success true/false" in capsys.readouterr().err
    empty = _results(tmp_path / "empty", [])
    code = cli.run_cli(cli.main, ["compare", str(empty), str(empty), "--names", "x,y"])
    assert code == 2 and "run x has no episodes" in capsys.readouterr().err

    # two runs of one perceptor are told apart by their paths
    same = _results(tmp_path / "same", [("rotate", 0, False), ("rotate", 1, False)])
    assert cli.main(["compare", str(a), str(same)]) == 0
    out = capsys.readouterr().out
    assert f"# ramp-lite compare: {a} (A) against {same} (B)" in out
    assert "| plain | 2 | 50.0 | 0.0 | +50.0 | 0 | 1 | 0 | 1 | 1.000 |" in out
