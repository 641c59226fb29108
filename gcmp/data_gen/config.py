"""The data config: scene sources, sampling, rendering, expressions, splits (configs/data/*.yaml)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gcmp.config import config_error
from gcmp.data_gen.expressions import ExpressionConfig
from gcmp.data_gen.render import RenderConfig
from gcmp.data_gen.scene import SceneConfig
from gcmp.data_gen.writer import SPLITS

# Where scenes come from: the scene randomizer (`scene`, `render`) or the ramp_lite task suite.
SOURCES = ("random", "ramp_suite")
# Splits the task suite's scenes can go to: the held-out splits hold out combinations, objects
# and templates of the randomizer's scenes, which a task's own scenes do not promise to avoid.
SUITE_SPLITS = ("train", "val", "test_suite")


def _default_fractions() -> dict[str, float]:
    return {
        "train": 0.8,
        "val": 0.05,
        "test": 0.05,
        "test_l2_combos": 0.035,
        "test_l3_objects": 0.035,
        "test_l4_templates": 0.03,
    }


@dataclass
class SplitConfig:
    """How scenes are assigned to splits and what each held-out split holds out.

    Args:
        fractions: share of scenes per split (must sum to 1).
        heldout_combos: [asset, color] pairs never seen in train/val/test (split test_l2_combos).
        heldout_objects: asset names never seen in train/val/test (split test_l3_objects).
        heldout_templates: expression template ids used only in split test_l4_templates.
    """

    fractions: dict[str, float] = field(default_factory=_default_fractions)
    heldout_combos: list[tuple[str, str]] = field(
        default_factory=lambda: [("heart", "red"), ("star", "blue"), ("block", "green"), ("cup", "yellow")])
    heldout_objects: list[str] = field(default_factory=lambda: ["pentagon", "orange"])
    heldout_templates: list[str] = field(default_factory=lambda: [
        "simple_see", "simple_bare", "attr_same_every", "spatial_ordinal_counting", "spatial_between_that", "know_all"])

    def validate(self) -> None:
        for name, value in self.fractions.items():
            if name not in SPLITS:
                raise config_error(f"splits.fractions.{name}", f"unknown split (known: {', '.join(SPLITS)})")
            if value < 0:
                raise config_error(f"splits.fractions.{name}", f"must be >= 0, got {value}")
        total = sum(self.fractions.values())
        if abs(total - 1.0) > 1e-6:
            raise config_error("splits.fractions", f"must sum to 1, got {total:.4f}")
        for split, held in (
            ("test_l2_combos", self.heldout_combos),
            ("test_l3_objects", self.heldout_objects),
            ("test_l4_templates", self.heldout_templates),
        ):
            if self.fractions.get(split, 0) > 0 and not held:
                key = {"test_l2_combos": "heldout_combos", "test_l3_objects": "heldout_objects",
                       "test_l4_templates": "heldout_templates"}[split]
                raise config_error(f"splits.{key}", f"is empty but split {split} has a fraction > 0")


@dataclass
class SuiteSourceConfig:
    """The `ramp_suite` source: scenes of the ramp_lite task suite, as its environment shows them.

    Each scene is the first frame of an episode of a suite task (with `moved`, some scenes show it
    after random moves of the robot; `ramp_lite.tasks.Suite.episode`, the same code path `ramp-lite
    run` uses), built, settled and rendered by ramp_lite's environment with the tasks file's
    `env.render` settings: objects, containers, distractors, table, camera, lighting and image
    size are the suite's own. Episode seeds start at 2**63,
    far from `ramp-lite run`'s (`--seed` + episode), so the dataset never holds an evaluated
    episode. Scenes with a held-out object or combination (`splits.heldout_*`) are drawn again.

    Args:
        tasks_file: the task suite YAML (null: ramp_lite's configs/ramp/tasks.yaml).
        tasks: suite tasks to draw scenes from, each equally often (null: every task).
        task_weights: weights of some of those tasks (the others weigh 1): a task of weight 3 is
            drawn three times as often as one of weight 1 (per listing, if `tasks` lists it twice),
            0 never (the quick start's mix draws more sweep scenes, whose zones and lines are rare
            and large: docs/tiny_recipe.md).
        fractions: share of the suite's scenes per split (train, val, test_suite; sums to 1).
        moved: the chance that a scene is shown after random moves instead of as its first frame
            (0: first frames only): 1 to `max_moves` pick-and-place actions of the environment's
            robot (`pick_place_world`, what the programs' `pick_place` does), each taking a random
            object that is neither a container nor a fixture into a random container of the scene
            (with chance `into`) or onto a free spot, so that objects lie in bowls and on pads, and
            elsewhere than they started, as a program's steps leave them (the planner asks for them
            again there: docs/tiny_recipe.md).
        max_moves: the most actions before a mid-episode scene (an integer >= 1).
        into: the chance that one of those actions takes its object into a container (where the
            scene has one) rather than onto a free spot (0.5: half and half). At 1 every action of a
            scene with containers leaves an object lying in one, the sight the planner's calls meet
            in the restore task and that first frames show once per pick_in_order scene.
    """

    tasks_file: str | None = None
    tasks: list[str] | None = None
    task_weights: dict[str, float] = field(default_factory=dict)
    fractions: dict[str, float] = field(default_factory=lambda: {"train": 0.9, "val": 0.05, "test_suite": 0.05})
    moved: float = 0.0
    max_moves: int = 2
    into: float = 0.5

    def validate(self) -> None:
        if isinstance(self.moved, bool) or not isinstance(self.moved, (int, float)) or not 0 <= self.moved <= 1:
            raise config_error("ramp_suite.moved", f"must be a share from 0 to 1, got {self.moved!r}")
        if isinstance(self.max_moves, bool) or not isinstance(self.max_moves, int) or self.max_moves < 1:
            raise config_error("ramp_suite.max_moves", f"must be an integer >= 1, got {self.max_moves!r}")
        if isinstance(self.into, bool) or not isinstance(self.into, (int, float)) or not 0 <= self.into <= 1:
            raise config_error("ramp_suite.into", f"must be a chance from 0 to 1, got {self.into!r}")
        if self.tasks_file is not None and not Path(self.tasks_file).is_file():
            raise config_error("ramp_suite.tasks_file", f"file not found: {self.tasks_file}")
        if self.tasks is not None and not self.tasks:
            raise config_error("ramp_suite.tasks", "is an empty list (leave it out for every task)")
        for name, weight in self.task_weights.items():
            if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not 0 <= weight < float("inf"):
                raise config_error(f"ramp_suite.task_weights.{name}", f"a weight must be a number >= 0, got {weight!r}")
        for name, value in self.fractions.items():
            if name not in SUITE_SPLITS:
                raise config_error(f"ramp_suite.fractions.{name}",
                                   f"the suite's scenes go to {', '.join(SUITE_SPLITS)} only")
            if not value >= 0:
                raise config_error(f"ramp_suite.fractions.{name}", f"must be >= 0, got {value}")
        total = sum(self.fractions.values())
        if abs(total - 1.0) > 1e-6:
            raise config_error("ramp_suite.fractions", f"must sum to 1, got {total:.4f}")


@dataclass
class DataConfig:
    """Everything that determines a generated dataset (together with the code version).

    Args:
        seed: master seed; scene i uses an RNG derived from (seed, i).
        num_scenes: number of scenes over all splits.
        scenes_per_chunk: scenes per unit of work (and of resume).
        rows_per_file: rows per final parquet shard.
        catalogue_extra: user catalogue YAML files added to the built-in catalogue.
        templates_file: a templates YAML replacing the built-in one (None: built-in).
        preview_scenes: scenes shown in preview.png.
        sources: share of the scenes each source makes (weights, normalised): `random` (the
            scene randomizer: `scene`, `render`) and `ramp_suite` (the task suite: `ramp_suite`).
    """

    seed: int = 0
    num_scenes: int = 1000
    scenes_per_chunk: int = 25
    rows_per_file: int = 1000
    catalogue_extra: list[str] = field(default_factory=list)
    templates_file: str | None = None
    preview_scenes: int = 12
    sources: dict[str, float] = field(default_factory=lambda: {"random": 1.0})
    ramp_suite: SuiteSourceConfig = field(default_factory=SuiteSourceConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    expressions: ExpressionConfig = field(default_factory=ExpressionConfig)
    splits: SplitConfig = field(default_factory=SplitConfig)

    def validate(self) -> None:
        if self.num_scenes < 1:
            raise config_error("num_scenes", f"must be >= 1, got {self.num_scenes}")
        if self.scenes_per_chunk < 1:
            raise config_error("scenes_per_chunk", f"must be >= 1, got {self.scenes_per_chunk}")
        if self.rows_per_file < 1:
            raise config_error("rows_per_file", f"must be >= 1, got {self.rows_per_file}")
        for name, weight in self.sources.items():
            if name not in SOURCES:
                raise config_error(f"sources.{name}", f"unknown scene source (known: {', '.join(SOURCES)})")
            if not weight >= 0:
                raise config_error(f"sources.{name}", f"a weight must be >= 0, got {weight}")
        if not sum(self.sources.values()) > 0:
            raise config_error("sources", "needs a source with a weight > 0")

    def weight(self, source: str) -> float:
        """The share of scenes `source` makes (0 for a source the config does not name)."""
        return self.sources.get(source, 0.0) / sum(self.sources.values())
