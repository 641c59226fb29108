"""One suite run with 20 faulty programs among the planned ones: 20 failed episodes, each with its
reason, and every other episode played and scored (the executor survives any program)."""

from __future__ import annotations

import json

from ramp_lite.generators import TemplateGenerator
from ramp_lite.perceptors import OraclePerceptor
from ramp_lite.planner import Planner, PlannerConfig
from ramp_lite.runner import EpisodeRunner, run_suite, write_results
from ramp_lite.sandbox import SandboxLimits

# (program, the failure reason it must get)
FAULTY = [
    ("m = [1]\nfor i in range(150000): m = map(abs, m)\nx = list(m)", "sandbox: program crashed"),
    ("x = sorted([[0] * 10**6] * 10**6)", "sandbox: limit exceeded"),  # one C call: the watchdog
    ("detect(lambda q: q)", "program raised TypeError"),  # not a value the API can receive
    ("y = [[0] * 10**6] * 10**6\nz = list(map(list, y))", "sandbox: limit exceeded"),  # RLIMIT_AS
    ("import os\nos.system('true')", "sandbox: program rejected"),
    ("x = " + "+".join(["1"] * 9000), "sandbox: program rejected"),
    ("s = '%(k)500000000s' % {'k': 1}", "sandbox: limit exceeded"),
    ("while True:\n    x = 1", "sandbox: limit exceeded"),
    ("def f(n):\n    return f(n + 1)\nf(0)", "sandbox: limit exceeded"),
    ("for i in range(1000):\n    detect('the bowl')", "sandbox: limit exceeded"),
    ("x = 1 / 0", "program raised ZeroDivisionError"),
    ("b = detect('the bowl')[0]\npick_place(b, free_spot())\nx = [][0]", "program raised IndexError"),
    ("pick_place('the bowl', 3)", "program raised GcmpError"),
    ("detect(42)", "program raised GcmpError"),
    ("x = ().__class__.__mro__", "sandbox: program rejected"),
    ("x = open('/etc/passwd')", "sandbox: program rejected"),
    ("x = [0] * 10**10", "sandbox: program rejected"),
    ("s = 'ab'\nfor i in range(40):\n    s += s", "sandbox: limit exceeded"),
    ("try:\n    while True:\n        pass\nexcept Exception:\n    pass", "sandbox: limit exceeded"),
    ("pick_place(locate('the purple unicorn'), free_spot())", "program raised"),
]
GOOD = 6  # episodes whose planned program runs as planned


class FaultyGenerator(TemplateGenerator):
    """The template generator, but the first len(FAULTY) programs it plans are replaced by faulty ones."""

    def __init__(self):
        super().__init__()
        self.queue = [code + "\n" for code, _ in FAULTY]

    def generate(self, prompt):
        planned = super().generate(prompt)
        return self.queue.pop(0) if self.queue else planned


def test_a_suite_with_twenty_faulty_programs_finishes_and_scores_the_rest(suite, env, tmp_path):
    planner = Planner(PlannerConfig(rerank=False), generator=FaultyGenerator())
    runner = EpisodeRunner(suite, env, OraclePerceptor(), SandboxLimits(max_seconds=3.0, max_memory_mb=256))
    played = run_suite(runner, planner, len(FAULTY) + GOOD, variants=["plain"], tasks=["visual_manipulation"])
    summary = write_results(tmp_path, played, {}, "faulty programs")

    results = [p.result for p in played]
    for (code, reason), result in zip(FAULTY, results):
        assert not result.success and result.reason.startswith(reason), (code, result.reason, result.error)
        assert result.error  # the full message
    assert all(r.success and r.reason is None for r in results[len(FAULTY):]), [r.error for r in results]
    saved = json.loads((tmp_path / "results.json").read_text())
    assert len(saved["episodes"]) == len(FAULTY) + GOOD
    assert sum(summary["plain"]["failures"].values()) == len(FAULTY)
    assert summary["plain"]["average"] == GOOD / (len(FAULTY) + GOOD)
