"""The data config: scene sampling, rendering, expressions, splits (configs/data/*.yaml)."""

from __future__ import annotations

from dataclasses import dataclass, field

from gcmp.config import config_error
from gcmp.data_gen.expressions import ExpressionConfig
from gcmp.data_gen.render import RenderConfig
from gcmp.data_gen.scene import SceneConfig
from gcmp.data_gen.writer import SPLITS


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
        "simple_see", "attr_same_every", "spatial_ordinal_counting", "spatial_between_that", "know_all"])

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
    """

    seed: int = 0
    num_scenes: int = 1000
    scenes_per_chunk: int = 25
    rows_per_file: int = 1000
    catalogue_extra: list[str] = field(default_factory=list)
    templates_file: str | None = None
    preview_scenes: int = 12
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
