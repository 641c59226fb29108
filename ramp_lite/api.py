"""The robot API that generated programs call, and its documentation for prompts.

A program is plain Python that uses only the names in `API_NAMES` (plus a few safe
builtins, see `ramp_lite.sandbox`). Perception works in image pixels: `detect`
returns boxes, `locate` one point; actions take boxes or points and the
environment turns them into world positions through depth and the camera. The
environment implements `RobotAPI`; the sandbox exposes its methods by these names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable


@dataclass(frozen=True)
class Point:
    """A pixel position in the camera image (x to the right, y down)."""

    x: float
    y: float


@dataclass(frozen=True)
class Box:
    """An axis-aligned pixel box `(x1, y1)`-`(x2, y2)`, optionally with a detector score."""

    x1: float
    y1: float
    x2: float
    y2: float
    score: float = 1.0

    @property
    def center(self) -> Point:
        """The box centre as a `Point`."""
        return Point((self.x1 + self.x2) / 2.0, (self.y1 + self.y2) / 2.0)

    @property
    def width(self) -> float:
        return self.x2 - self.x1

    @property
    def height(self) -> float:
        return self.y2 - self.y1


Target = Box | Point


@runtime_checkable
class RobotAPI(Protocol):
    """What an environment offers to a program; method names are the program's names."""

    def detect(self, query: str) -> list[Box]:
        """Boxes of every object matching `query`, best first; an empty list when none."""

    def locate(self, query: str) -> Point | None:
        """One pixel point on the object matching `query`, or None when there is none."""

    def detect_same(self, attribute: str, reference_query: str) -> list[Box]:
        """Boxes of the objects sharing `attribute` ("shape", "color", "texture" or "profile") with
        the object matching `reference_query`, the reference itself and containers excluded."""

    def pick_place(self, pick: Target, place: Target, yaw: float | None = None) -> bool:
        """Pick the object at `pick` and place it at `place` (rotated to `yaw` degrees if given);
        True when the object was grasped and released."""

    def rotate(self, obj: Target, degrees: float) -> bool:
        """Rotate the object at `obj` in place by `degrees` (counter-clockwise seen from above)."""

    def push(self, start: Target, end: Target) -> bool:
        """Drag the spatula along the table from `start` to `end`, shoving what is in its way;
        True when something moved."""

    def sweep(self, obj: Target, place: Target, avoid: Box | None = None) -> bool:
        """Push the object at `obj` with the spatula until it lies at `place`; with `avoid` (the box
        of something not to touch, e.g. a line) the object goes around it. True when it moved."""

    def free_spot(self) -> Point:
        """A pixel point on the table with no object near it (to put something aside)."""

    def get_image(self) -> Any:
        """The current RGB camera image, an `H x W x 3` uint8 array."""


API_NAMES: tuple[str, ...] = (
    "detect", "locate", "detect_same", "pick_place", "rotate", "push", "sweep", "free_spot", "get_image",
)
"""The functions a program may call; each is the `RobotAPI` method of the same name."""

ACTION_NAMES: tuple[str, ...] = ("pick_place", "rotate", "push", "sweep")
"""The API functions that act (the primitives a task names)."""

BOX_ATTRIBUTES: tuple[str, ...] = ("x1", "y1", "x2", "y2", "score", "center", "width", "height")
POINT_ATTRIBUTES: tuple[str, ...] = ("x", "y")

API_DOC = '''\
# Robot API. Programs are plain Python using only these functions (no imports).
# Pixel coordinates: x to the right, y down. A Box has x1, y1, x2, y2, score,
# center (a Point), width, height; a Point has x, y. Point(x, y) and
# Box(x1, y1, x2, y2) can be built directly.

def detect(query: str) -> list[Box]:
    """All objects matching the description, best first; [] when there is none.
    Queries can name objects ("the red block"), relations ("the block left of the cup",
    "the object to the right of the green star") or knowledge ("something edible")."""

def locate(query: str) -> Point | None:
    """One pixel point on the object matching the description, or None."""

def detect_same(attribute: str, reference_query: str) -> list[Box]:
    """Objects with the same "shape", "color", "texture" or "profile" (square or round outline
    seen from above) as the reference object (the reference itself and containers excluded)."""

def pick_place(pick: Box | Point, place: Box | Point, yaw: float | None = None) -> bool:
    """Pick the object at `pick` and put it at `place`; True on success."""

def rotate(obj: Box | Point, degrees: float) -> bool:
    """Rotate the object in place by `degrees` (counter-clockwise seen from above;
    a negative angle turns clockwise)."""

def push(start: Box | Point, end: Box | Point) -> bool:
    """Drag a spatula along the table from `start` to `end`, shoving what is in its way."""

def sweep(obj: Box | Point, place: Box | Point, avoid: Box | None = None) -> bool:
    """Push the object at `obj` with the spatula until it lies at `place`; with `avoid`
    (the box of something it must not touch, e.g. a line) it goes around that."""

def free_spot() -> Point:
    """A point on the table with no object near it (to put something aside)."""

def get_image():
    """The current RGB camera image (H x W x 3 uint8 array)."""
'''
