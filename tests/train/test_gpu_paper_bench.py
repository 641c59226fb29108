"""bench/gpu_paper.py's dry run: the GPU measurement's code, on a CPU at toy size."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench" / "gpu_paper.py"


def test_gpu_paper_bench_runs_both_variants_on_the_papers_path(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("bench_gpu_paper", BENCH)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert bench.main(["--tiny", "--steps", "4", "--work", str(tmp_path)]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["tiny"] and result["effective_batch_size"] == 8
    for name in ("uncached", "cached"):
        assert result[f"{name}_steps"] == 4 and result[f"{name}_samples_per_s"] > 0
        assert result[f"{name}_peak_rss_mib"] > 0
        # the paper's layout: frozen encoder and LM loaded by reference, only projector and LoRA saved
        saved = {p.name for p in (tmp_path / name / "final").iterdir()}
        assert {"lm_adapter", "projector.safetensors"} <= saved
        assert not saved & {"lm.safetensors", "vision.safetensors"}
    assert (tmp_path / "feature_cache" / "meta.json").is_file()  # the cached run used the feature cache
