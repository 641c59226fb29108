"""`gcmp quickstart --smoke` through the real CLI: every stage, every artefact of the report, the
terminal output, the report in a browser, resumability."""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
from types import SimpleNamespace

import pytest

from gcmp.errors import run_cli
from gcmp.quickstart import STAGES, QuickstartConfig, main


@contextlib.contextmanager
def _terminal(path):
    """Capture what a user's terminal shows: this process's prints and the sub-commands' stderr."""
    out = io.StringIO()
    saved = os.dup(2)
    with open(path, "w") as err:
        os.dup2(err.fileno(), 2)
        try:
            with contextlib.redirect_stdout(out):
                yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)


# The first test to ask for `smoke` runs the quick start (15-20 minutes when the 2-core
# development machine is shared), so these tests get more than the suite's 900 s.
SMOKE_TIMEOUT = pytest.mark.timeout(2400)


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    """One smoke quick start for the module: (output folder, stdout, the sub-commands' stderr)."""
    root = tmp_path_factory.mktemp("qs")
    out = root / "qs"
    with _terminal(root / "stderr.txt") as stdout:
        code = run_cli(main, ["quickstart", "--smoke", "--out", str(out)])
    assert code == 0
    return SimpleNamespace(out=out, stdout=stdout.getvalue(), stderr=(root / "stderr.txt").read_text())


@SMOKE_TIMEOUT
@pytest.mark.slow
def test_smoke_quickstart_writes_the_whole_report(smoke, capsys):
    out = smoke.out
    for stage in STAGES:
        assert (out / ".stages" / f"{stage}.json").is_file(), stage
    for path in ["report.html", "report.md", "training.png", "data/preview.png", "data/README.md",
                 "train/final/config.json", "eval/gcmp-metrics.json", "eval/name-only-metrics.json",
                 "eval/name-only-trained-metrics.json", "ramp/name-only-trained/results.json",
                 "eval/report/report.html", "eval/report/bars.png", "ramp/oracle/results.json",
                 "ramp/gcmp/results.json", "ramp/name-only/results.json", "ramp/ablate/ablation.md",
                 "ramp/perceive/gcmp/perception.json", "ramp/perceive/name-only/perception.json",
                 "logs/train.log"]:
        assert (out / path).is_file(), path
    page = (out / "report.html").read_text()
    for heading in ["Dataset", "Training", "Perception", "Simple perception", "End-to-end task success",
                    "Perception on the task suite's own queries", "Levels (layout of the paper", "Planner ablations",
                    "GCMP against name-only, episode by episode",
                    "Provenance", "GCMP examples, right and wrong", "Smoke run", "From the dataset to the planner"]:
        assert heading in page, heading
    assert page.count("<table>") >= 7
    # the main page's own gallery: a card for each reference type among the smoke run's answered test expressions
    from gcmp.eval.predictions import read_predictions
    from gcmp.eval.references import load_truth

    answered = len(read_predictions(out / "eval" / "gcmp-test.jsonl"))
    types = {t.type for t in load_truth(out / "data", "test")[:answered]}
    assert len(types) >= 2 and set(re.findall(r"<img src='gallery/([a-z]+)_\d+_0\.png'", page)) == types
    md = (out / "report.md").read_text()
    # Success cells carry their episodes, the provenance lists the stages in run order with a total.
    assert re.search(r"\| visual_manipulation \| \d+\.\d \((\d)/(\d)\) \|", md)  # one episode at each level
    assert "1 episodes" not in md and "1 episode per task, level" in md
    provenance = md.split("## Provenance")[1]
    order = [re.search(rf"^\| {s} \|", provenance, re.M).start() for s in STAGES[:-1]]
    assert order == sorted(order) and "| **total** |" in provenance
    assert "python -m gcmp.train --config" in provenance  # the commands that made the figures
    metrics = json.loads((out / "eval" / "gcmp-metrics.json").read_text())
    assert metrics["overall"]["n_expressions"] > 0 and set(metrics["by_split"]) >= {"test"}
    # GCMP's missed suite queries, each with what was wanted and what its top box was
    perceived = json.loads((out / "ramp" / "perceive" / "gcmp" / "perception.json").read_text())
    missed = [(t, m) for t, r in perceived["tasks"].items() for m in r["failed"]]
    assert ("GCMP's misses" in md) == bool(missed)
    if missed:
        task, miss = missed[0]
        assert f"| {task} | {miss['seed']} | {miss['query']} |" in md

    # `predict_overrides`: evaluation and the planner read train/predict, train/final's weights with them
    final, predict = (json.loads((out / "train" / n / "config.json").read_text())["config"]["pointer"]
                      for n in ("final", "predict"))
    assert predict["crop_fact_match"] is True and final["crop_fact_match"] is False
    assert "gcmp:" + str(out / "train" / "predict") == json.loads(
        (out / "ramp" / "gcmp" / "results.json").read_text())["config"]["perceptor"]
    assert "evaluation and the planner use `train/predict/`" in md
    # GCMP and each name-only paired on their episodes: the episodes each alone won, counted from results.json
    rivals = ("name-only", "name-only-trained")
    runs = {n: {(e["task"], e["level"], e["seed"], e["variant"]): e["success"] for e in
                json.loads((out / "ramp" / n / "results.json").read_text())["episodes"]} for n in ("gcmp", *rivals)}
    for rival in rivals:
        for variant in ("plain", "enriched"):
            keys = [k for k in runs["gcmp"] if k[3] == variant]
            alone = [sum(runs[a][k] and not runs[b][k] for k in keys) for a, b in (("gcmp", rival), (rival, "gcmp"))]
            assert re.search(rf"^\| {rival} \| {variant} \| {len(keys)} \| [\d.]+ \| [\d.]+ \| \d+ \| {alone[0]} \| "
                             rf"{alone[1]} \| \d+ \| [\d.]+ \|$", md.split("episode by episode")[1], re.M), (rival, variant)
    # name-only-trained is ramp_lite's name-only:DATA of the quick start's own dataset
    trained = json.loads((out / "ramp" / "name-only-trained" / "results.json").read_text())["config"]["perceptor"]
    assert trained == f"name-only:{out / 'data'}"
    assert "--checkpoint train/predict" in smoke.stdout

    capsys.readouterr()
    assert run_cli(main, ["quickstart", "--smoke", "--out", str(out)]) == 0  # finished stages are reused
    assert capsys.readouterr().out.count("done before") == len(STAGES)
    assert run_cli(main, ["quickstart", "--smoke", "--out", str(out), "ramp_episodes=2"]) == 2  # another config


@SMOKE_TIMEOUT
@pytest.mark.slow
def test_smoke_quickstart_terminal_shows_stages_and_a_summary_without_banners(smoke):
    n = len(STAGES)
    for k, stage in enumerate(STAGES, 1):
        assert re.search(rf"^\[{k}/{n}\] {stage}: .+, about \d+ (s|min)$", smoke.stdout, re.M), stage
    assert "about" in smoke.stdout and "left" in smoke.stdout
    summary = smoke.stdout.split("Summary")[1]
    assert all(re.search(rf"^{s} ", summary, re.M) for s in STAGES) and re.search(r"^total ", summary, re.M)
    # Library banners and bars are off; training's JSON line sits in its log, not on the terminal.
    terminal = smoke.stdout + smoke.stderr
    assert "Loading weights" not in terminal and "wandb" not in terminal.lower()
    assert '"final_dir"' not in terminal and '"final_dir"' in (smoke.out / "logs" / "train.log").read_text()
    # The generator's bar moves per scene (36 scenes in chunks of 25 gave only 0, 25 and 36).
    counts = {int(c) for c in re.findall(r"generate:.*?\b(\d+)/36\b", smoke.stderr)}
    assert len(counts) > 4, counts


@SMOKE_TIMEOUT
@pytest.mark.slow
def test_smoke_report_reads_at_800_and_1300_px_and_every_image_loads(smoke, browser):
    for page in (smoke.out / "report.html", smoke.out / "eval" / "report" / "report.html"):
        for width in (800, 1300):
            layout = browser(page, width)
            assert layout["scroll_width"] <= layout["window_width"], (page, width, layout)
            assert layout["images"] >= 4 and layout["broken"] == [], (page, width, layout)


@SMOKE_TIMEOUT
@pytest.mark.slow
def test_bench_loop_reads_the_finished_quick_start(smoke):
    """`python bench/loop.py OUT`: the loop figures from the quick start's own outputs, with the
    per-level success table and the perceive misses, then one JSON line."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "bench" / "loop.py"
    proc = subprocess.run([sys.executable, str(script), str(smoke.out)], capture_output=True, text=True, check=True)
    text, last = proc.stdout.rsplit("\n", 2)[0], proc.stdout.strip().splitlines()[-1]
    fig = json.loads(last)["figures"]
    gcmp = fig["perceptors"]["gcmp"]
    levels = gcmp["success"]["plain"]["levels"]
    assert levels and all(r["episodes"] > 0 for r in levels.values())
    assert "| perceptor | " + " | ".join(sorted(levels)) + " |" in text
    rate = gcmp["perceive"]["hit_rate"]
    assert f"| gcmp | {'-' if rate is None else f'{100 * rate:.1f}'} (" in text
    calls = gcmp["success"]["plain"]["calls"]  # every perception call of the gcmp run, scored at run time
    assert calls["asked"] > 0 and calls["answerable"] > 0
    assert f"{100 * calls['top_hit']:.1f} / {100 * calls['complete']:.1f} (n={calls['answerable']})" in text
    assert "Stage times: data" in text and "oracle" in text
    for key, rival in (("paired", "name-only"), ("paired_trained", "name-only-trained")):
        assert set(fig[key]) == set(gcmp["success"]) and fig[key]
        for variant, r in fig[key].items():  # GCMP and each name-only paired on their episodes (`ramp-lite compare`)
            assert r["both"] + r["only gcmp"] + r[f"only {rival}"] + r["neither"] == r["episodes"] > 0
            assert f"{variant}: only gcmp won {r['only gcmp']}, only {rival} {r[f'only {rival}']} of {r['episodes']} " \
                   f"(sign test p = {r['p_value']:.3f})" in text
    assert "| name-only-trained | test | " in text and "success_plain_gcmp_minus_name_only_trained" in last
    assert "(suite scenes: sweep_without_exceeding 3x as often)" in text.splitlines()[0]  # the report's words
    bad = subprocess.run([sys.executable, str(script), str(smoke.out / "nope")], capture_output=True, text=True)
    assert bad.returncode == 2 and "not a quick start folder" in bad.stderr


@SMOKE_TIMEOUT
@pytest.mark.slow
def test_a_quick_start_from_before_name_only_trained_still_reports(smoke, tmp_path):
    """A quick start folder without name-only-trained's outputs (made before it): the report is
    written again without it, and `bench/loop.py` reads it, pairing GCMP with name-only only."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    old = tmp_path / "old"
    shutil.copytree(smoke.out, old)
    for path in [old / "ramp" / "name-only-trained", *old.glob("eval/name-only-trained*"), old / ".stages" / "report.json"]:
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    assert run_cli(main, ["quickstart", "--smoke", "--out", str(old)]) == 0
    md = (old / "report.md").read_text()
    report = md.split("## Provenance")[0]  # the stages' own lines name what each ran
    assert "name-only-trained" not in report and "| name-only | plain |" in report
    script = Path(__file__).resolve().parents[2] / "bench" / "loop.py"
    proc = subprocess.run([sys.executable, str(script), str(old)], capture_output=True, text=True, check=True)
    fig = json.loads(proc.stdout.strip().splitlines()[-1])
    assert "name-only-trained" not in fig["figures"]["perceptors"] and "paired_trained" not in fig["figures"]
    assert fig["figures"]["paired"] and "success_plain_gcmp_minus_name_only" in fig


@SMOKE_TIMEOUT
@pytest.mark.slow
def test_bench_prediction_settings_runs_the_planner_with_and_without_them(smoke, tmp_path):
    """`python bench/prediction_settings.py CKPT --set KEY=VALUE`: the checkpoint as trained and a copy
    with its model config changed, each through `ramp-lite perceive` and `ramp-lite run`; the
    original is left as it is; a key the model config lacks is an error before anything runs."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "bench" / "prediction_settings.py"
    ckpt = smoke.out / "train" / "final"
    before = (ckpt / "config.json").read_text()
    cmd = [sys.executable, str(script), str(ckpt), "--set", "model.pointer.crop_nms=0.3", "--set",
           "pointer.crop_proposals=5", "--only", "visual_manipulation", "--episodes", "1", "--out", str(tmp_path / "ps")]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
    fig = json.loads(proc.stdout.strip().splitlines()[-1])
    assert set(fig["rows"]) == {"baseline", "settings"}
    for row in fig["rows"].values():
        assert row["queries"] > 0 and 0 <= row["hits"] <= row["queries"]
        assert set(row["variants"]["plain"]["tasks"]) == {"visual_manipulation"}
    pointer = json.loads((tmp_path / "ps" / "settings" / "checkpoint" / "config.json").read_text())["config"]["pointer"]
    assert (pointer["crop_nms"], pointer["crop_proposals"]) == (0.3, 5)
    assert (ckpt / "config.json").read_text() == before
    ran = json.loads((tmp_path / "ps" / "settings" / "run" / "results.json").read_text())["config"]
    assert "settings/checkpoint" in json.dumps(ran)  # the copy was the perceptor
    runs = [{(e["task"], e["level"], e["seed"]): e["success"] for e in
             json.loads((tmp_path / "ps" / row / "run" / "results.json").read_text())["episodes"]}
            for row in ("settings", "baseline")]
    paired = fig["paired"]["plain"]  # the rows paired on their episodes (`ramp-lite compare`)
    assert (paired["only settings"], paired["only baseline"], paired["episodes"]) == (
        sum(runs[0][k] and not runs[1][k] for k in runs[0]), sum(runs[1][k] and not runs[0][k] for k in runs[0]),
        len(runs[0]))
    assert f"only settings won {paired['only settings']}, only baseline {paired['only baseline']}" in proc.stdout
    bad = subprocess.run(cmd[:3] + ["--set", "pointer.nope=1", "--out", str(tmp_path / "bad")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "pointer.nope" in bad.stderr and not (tmp_path / "bad").exists()


@SMOKE_TIMEOUT
@pytest.mark.slow
def test_bench_fixture_boxes_reads_the_boxes_of_a_kind_of_object(smoke):
    """`python bench/fixture_boxes.py OUT --kinds K`: per kind, where the pointer pointed and the
    boxes' IoU at each refiner pass count, one row per kind and one JSON line; a kind no scene
    holds, or a folder that is not a quick start, is an error (exit 2)."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "bench" / "fixture_boxes.py"
    args = [sys.executable, str(script), str(smoke.out), "--kinds", "bowl", "--scenes", "2", "--passes", "0,2"]
    proc = subprocess.run(args, capture_output=True, text=True, check=True)
    fig = json.loads(proc.stdout.strip().splitlines()[-1])
    assert fig["scenes"] == 2 and set(fig["figures"]) <= {"bowl", "other"} and "bowl" in fig["figures"]
    for row in fig["figures"].values():
        assert sum(row["pointed"].values()) == row["n"] and set(row["iou"]) == {"0", "2"}
        assert all(0 <= v <= 1 for v in row["iou"].values()) and all(0 <= h <= row["n"] for h in row["hits"].values())
        assert row["true_size"][0] > 0 and row["true_size"][1] > 0 and len(row["coarse_size"]) == 2
    assert f"| bowl | {fig['figures']['bowl']['n']} |" in proc.stdout
    none = subprocess.run(args[:3] + ["--kinds", "no such shape"], capture_output=True, text=True)
    assert none.returncode == 2 and "no scene of split train holds a no such shape" in none.stderr
    passes = subprocess.run(args[:3] + ["--passes", "2,-1"], capture_output=True, text=True)
    assert passes.returncode == 2 and "pass counts >= 0" in passes.stderr
    bad = subprocess.run([sys.executable, str(script), str(smoke.out / "nope")], capture_output=True, text=True)
    assert bad.returncode == 2 and "not a finished quick start folder" in bad.stderr


def test_predict_overrides_are_model_settings_checked_before_anything_runs(tmp_path, capsys):
    """A `predict_overrides` entry that is not `model.KEY=VALUE`, names a key the model config lacks or
    does not fit the training config (crop_fact_match without crop_class_match) is exit 2 naming
    `predict_overrides`, with nothing written."""
    out = tmp_path / "qs"
    for bad, said in [("[pointer.crop_nms=0.3]", "model.KEY=VALUE"), ("[model.pointer.nope=1]", "pointer.nope"),
                      ("[model.pointer.crop_fact_match=true, model.pointer.crop_class_match=false]", "crop_fact_match")]:
        capsys.readouterr()
        assert run_cli(main, ["quickstart", "--smoke", "--out", str(out), f"predict_overrides={bad}"]) == 2, bad
        err = capsys.readouterr().err
        assert "predict_overrides" in err and said in err and not out.exists(), (bad, err)


def test_only_smoke_runs_carry_the_smoke_banner():
    from gcmp.report import _header_section

    real = _header_section(SimpleNamespace(cfg=QuickstartConfig()))
    smoke = _header_section(SimpleNamespace(cfg=QuickstartConfig(smoke=True, train_overrides=["max_steps=4"])))
    assert "Smoke run" not in str(real) and "Smoke run" in str(smoke) and "4 training steps" in str(smoke)


def test_report_names_the_mix_with_its_suite_task_weights(tmp_path):
    import yaml

    from gcmp.report import _mix_line

    (tmp_path / "config.yaml").write_text(yaml.safe_dump({
        "sources": {"random": 0.7, "ramp_suite": 0.3}, "render": {"width": 128, "height": 128},
        "ramp_suite": {"task_weights": {"sweep_without_exceeding": 3}}}, sort_keys=False))
    line = _mix_line(SimpleNamespace(data=tmp_path))
    assert line.startswith("Training mix: 70% random scenes of the scene randomizer (128x128 px); 30% scenes")
    assert "sweep_without_exceeding 3x as often" in line and "moves" not in line
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({
        "sources": {"ramp_suite": 1.0}, "ramp_suite": {"moved": 0.5, "max_moves": 3}}, sort_keys=False))
    assert "50% after 1-3 random moves of the robot" in _mix_line(SimpleNamespace(data=tmp_path))
    assert "into a container" not in _mix_line(SimpleNamespace(data=tmp_path))  # `into` 0.5, the default
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({
        "sources": {"ramp_suite": 1.0}, "ramp_suite": {"moved": 0.6, "into": 1.0}}, sort_keys=False))
    assert "60% after 1-2 random moves of the robot (100% of them into a container)" in _mix_line(
        SimpleNamespace(data=tmp_path))


def test_training_plot_puts_loss_and_accuracy_on_their_own_axes():
    from gcmp.report import training_figure

    records = [{"step": s, "loss": 7.0 - s / 10} for s in range(1, 5)] + [{"step": 4, "val_loss": 6.9, "val_acc50": 0.1}]
    fig = training_figure(records)
    labels = [[line.get_label() for line in ax.get_lines()] for ax in fig.axes]
    assert labels[1] == ["val_loss"] and labels[2] == ["val_acc50"]
    assert fig.axes[2].get_ylim() == (0, 1)
    for ax in fig.axes:
        low, high = ax.get_xlim()
        assert low == 0 and high >= 4  # a single validation point is shown against the whole run


def test_the_default_quick_start_is_planned_within_25_minutes_and_full_is_the_whole_recipe(tmp_path):
    """The quick start's own estimate (configs/quickstart/timing.yaml, refitted to measured runs)
    keeps the default within the 25 minutes a quick start may take on the 2-core machine, counting
    ramp_lite's episodes at every level; full.yaml trains tiny_cpu's whole budget."""
    from pathlib import Path

    from gcmp.config import load_config
    from gcmp.quickstart import Quickstart, suite_task_levels, train_steps

    configs = Path(__file__).resolve().parents[2] / "configs" / "quickstart"
    default = load_config(QuickstartConfig, configs / "default.yaml")
    full = load_config(QuickstartConfig, configs / "full.yaml")
    assert suite_task_levels(default) == 53  # L1 17, L2 17, L3 15, L4 4 tasks
    planned = Quickstart(default, tmp_path).plan()
    seconds = sum(s for _, s in planned.values() if s is not None)
    assert seconds <= 25 * 60, {name: round(s or 0) for name, (_, s) in planned.items()}
    assert train_steps(full) == 9000 and train_steps(default) < train_steps(full)
    assert sum(s for _, s in Quickstart(full, tmp_path).plan().values() if s is not None) > 25 * 60


def test_the_training_estimate_counts_the_crops_and_their_pretraining():
    """A step with `model.pointer.crops` costs `crop_step` more, and each `crop_pretrain` step
    `crop_pretrain_step` (both zero-cost when the crops are off, whatever crop_pretrain says)."""
    import dataclasses
    from pathlib import Path

    from gcmp.config import load_config
    from gcmp.quickstart import Timing, train_seconds

    timing = load_config(Timing, Path(__file__).resolve().parents[2] / "configs" / "quickstart" / "timing.yaml")
    base = QuickstartConfig(train_overrides=["max_steps=100"])
    plain = train_seconds(base, timing)
    assert plain == timing.command + timing.train_fixed + 100 * timing.train_step
    crops = dataclasses.replace(base, train_overrides=["max_steps=100", "model.pointer.crops=true",
                                                      "crop_pretrain.steps=50"])
    assert train_seconds(crops, timing) == plain + 100 * timing.crop_step + 50 * timing.crop_pretrain_step
    off = dataclasses.replace(base, train_overrides=["max_steps=100", "crop_pretrain.steps=50"])
    assert train_seconds(off, timing) == plain
