"""Run a program in one episode: the robot API over the environment and a perceptor, the
sandbox around the program, the task's success check after it.

`EnvAPI` is the `ramp_lite.api.RobotAPI` that programs call: perception goes to the
perceptor (on the current observation), actions to the environment; an action that the
environment reports as failed (nothing to pick where the program pointed) is remembered in
`EnvAPI.failures`. `execute` resets the environment to the episode (unless `reset=False`: a
re-planned program goes on from where the last one left the scene), runs the program through
`ramp_lite.sandbox.run_program` (in a child process under OS limits that sends each API call
back here, where `EnvAPI` answers it; the program is checked before anything runs, so a
rejected program leaves the scene untouched) and returns an `EpisodeResult` with the success
and, on failure, a short reason (counted in reports), the full error and the actions that
failed. A program that crashes its process, hangs inside one C call or exhausts its memory is
a failed episode like any other.

Every perception call a program makes is scored as it is made, against the oracle on the same
observation (`EnvAPI.queries`, `EpisodeResult.queries`): the queries a program builds at run time,
the later frames and the whole answer of `detect_same` and several-target queries, none of which
`ramp-lite perceive` (literal queries, top box, first frame) can see.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

from gcmp.errors import GcmpError
from ramp_lite.api import Box, Point
from ramp_lite.env import TabletopEnv
from ramp_lite.perceptors import OraclePerceptor, Perceptor
from ramp_lite.sandbox import (ProgramCrashed, ProgramFailed, SandboxLimit, SandboxLimits, SandboxViolation,
                               run_program)
from ramp_lite.tasks import Episode, Suite

SAME_ATTRIBUTES = {"shape": "shape", "color": "color", "colour": "color", "texture": "texture", "pattern": "texture",
                   "profile": "profile"}
_SAME_IOU = 0.7  # a box this close to the reference's box is the reference itself
HIT_IOU = 0.5  # a perception call's box is on a wanted object (also `ramp-lite perceive`'s hit)
_ORACLE = OraclePerceptor()


class NoTarget(GcmpError):
    """An action got no target (usually: the perception found nothing, `locate` gave None)."""


def _target(value, what: str) -> Box | Point:
    if value is None:
        raise NoTarget(f"{what} is None: the perception found no object")
    if not isinstance(value, (Box, Point)):
        raise GcmpError(f"{what} must be a Box or a Point, got {type(value).__name__}")
    return value


class EnvAPI:
    """The robot API of one episode (see `ramp_lite.api.RobotAPI`)."""

    def __init__(self, env: TabletopEnv, perceptor: Perceptor):
        self.env, self.perceptor = env, perceptor
        self.failures: list[str] = []  # actions the environment reported as failed, in order
        self.queries: list[dict] = []  # each perception call, scored against the oracle (`score_query`)

    def detect(self, query: str) -> list[Box]:
        obs = self.env.observe()
        boxes = self.perceptor.detect(_text(query, "detect"), obs)
        self.queries.append(score_query("detect", query, boxes, _truth(query, obs)))
        return boxes

    def locate(self, query: str) -> Point | None:
        obs = self.env.observe()
        locate = getattr(self.perceptor, "locate", None)
        if locate is not None:
            point = locate(_text(query, "locate"), obs)
        else:
            boxes = self.perceptor.detect(_text(query, "locate"), obs)
            point = boxes[0].center if boxes else None
        self.queries.append(score_query("locate", query, point, _truth(query, obs)))
        return point

    def detect_same(self, attribute: str, reference_query: str) -> list[Box]:
        attr = SAME_ATTRIBUTES.get(str(attribute).lower())
        if attr is None:
            raise GcmpError(f"detect_same: attribute must be shape, color, texture or profile, got {attribute!r}")
        ref = _text(reference_query, "detect_same").strip()
        if not ref.lower().startswith("the "):
            ref = "the " + ref
        obs = self.env.observe()
        query = f"all objects with the same {attr} as {ref}"
        boxes = _without_reference(self.perceptor.detect(query, obs), self.perceptor.detect(ref, obs))
        truth = _truth(query, obs)
        if truth is not None:
            truth = _without_reference(truth, _truth(ref, obs) or [])
        self.queries.append(score_query("detect_same", query, boxes, truth))
        return boxes

    def pick_place(self, pick: Box | Point, place: Box | Point, yaw: float | None = None) -> bool:
        pick = _target(pick, "pick_place: pick")
        done = self.env.pick_place(pick, _target(place, "pick_place: place"), None if yaw is None else float(yaw))
        if not done:
            self.failures.append(f"pick_place: nothing to pick at {_where(pick)}")
        return done

    def rotate(self, obj: Box | Point, degrees: float) -> bool:
        obj = _target(obj, "rotate: obj")
        done = self.env.rotate(obj, float(degrees))
        if not done:
            self.failures.append(f"rotate: nothing to turn at {_where(obj)}")
        return done

    def push(self, start: Box | Point, end: Box | Point) -> bool:
        return self.env.push(_target(start, "push: start"), _target(end, "push: end"))

    def sweep(self, obj: Box | Point, place: Box | Point, avoid: Box | None = None) -> bool:
        if avoid is not None and not isinstance(avoid, Box):
            raise GcmpError(f"sweep: avoid must be a Box, got {type(avoid).__name__}")
        return self.env.sweep(_target(obj, "sweep: obj"), _target(place, "sweep: place"), avoid)

    def free_spot(self) -> Point:
        return self.env.free_spot()

    def get_image(self):
        return self.env.get_image()


def _without_reference(boxes: list[Box], reference: list[Box]) -> list[Box]:
    """`boxes` less the reference object's (`detect_same` answers the others)."""
    return [b for b in boxes if _iou(b, reference[0]) < _SAME_IOU] if reference else boxes


def _truth(query: str, obs) -> list[Box] | None:
    """The oracle's boxes for `query` on `obs`; None where the oracle does not understand it."""
    try:
        return _ORACLE.detect(query, obs)
    except Exception:  # a query the expression engine cannot parse must not fail the episode it is scored in
        return None


def score_query(call: str, query: str, answer: list[Box] | Point | None, truth: list[Box] | None) -> dict:
    """One perception call against the oracle's `truth` (None: not understood; []: no object):
    `top_hit`, the first box (for `locate` the point) on one of the wanted objects (IoU >= 0.5; the
    point inside its box), as `ramp-lite perceive` scores; `complete`, the answer is exactly the
    wanted objects (each matched by its own box, none more; for `locate`, the top hit). Both None
    where the oracle has no answer to compare with (`truth` None or empty)."""
    record = {"call": call, "query": str(query), "wanted": None if truth is None else len(truth),
              "got": (0 if answer is None else 1) if not isinstance(answer, list) else len(answer),
              "top_hit": None, "complete": None}
    if not truth:
        return record
    if isinstance(answer, Point) or answer is None:
        hit = answer is not None and any(b.x1 <= answer.x <= b.x2 and b.y1 <= answer.y <= b.y2 for b in truth)
        record.update(top_hit=hit, complete=hit)
        return record
    record["top_hit"] = bool(answer) and max(_iou(answer[0], t) for t in truth) >= HIT_IOU
    unmatched = list(truth)
    for box in answer:  # each box on a wanted object of its own
        best = max(range(len(unmatched)), key=lambda i: _iou(box, unmatched[i]), default=None)
        if best is None or _iou(box, unmatched[best]) < HIT_IOU:
            record["complete"] = False
            return record
        unmatched.pop(best)
    record["complete"] = not unmatched
    return record


def _where(target: Box | Point) -> str:
    p = target.center if isinstance(target, Box) else target
    return f"pixel ({p.x:.0f}, {p.y:.0f})"


def _text(value, where: str) -> str:
    if not isinstance(value, str):
        raise GcmpError(f"{where}: the query must be a string, got {type(value).__name__}")
    return value


def _iou(a: Box, b: Box) -> float:
    w = min(a.x2, b.x2) - max(a.x1, b.x1)
    h = min(a.y2, b.y2) - max(a.y1, b.y1)
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return inter / (a.width * a.height + b.width * b.height - inter)


@dataclass
class EpisodeResult:
    """The outcome of one program in one episode."""

    task: str
    seed: int
    variant: str
    instruction: str
    success: bool
    reason: str | None  # short failure reason (counted in reports)
    error: str | None  # the full message
    code: str | None
    api_calls: int = 0
    steps: int = 0
    seconds: float = 0.0
    api_failures: list[str] = field(default_factory=list)  # actions the environment reported as failed
    queries: list[dict] = field(default_factory=list)  # each perception call scored (`score_query`)

    def to_dict(self) -> dict:
        return asdict(self)


def execute(suite: Suite, env: TabletopEnv, perceptor: Perceptor, episode: Episode, code: str, variant: str = "plain",
            limits: SandboxLimits | None = None, reset: bool = True) -> EpisodeResult:
    """Reset `env` to `episode` (unless `reset` is False), run `code` against the robot API, check the task."""
    start = time.monotonic()
    if reset:
        env.reset(episode.scene)
    result = EpisodeResult(episode.task, episode.seed, variant, episode.instruction(variant), False, None, None, code)
    api = EnvAPI(env, perceptor)
    try:
        run = run_program(code, api, limits)
        result.api_calls = run.api_calls
    except SandboxViolation as exc:
        result.reason, result.error = "sandbox: program rejected", str(exc)
    except SandboxLimit as exc:
        result.reason, result.error = "sandbox: limit exceeded", str(exc)
    except ProgramFailed as exc:
        result.reason, result.error = f"program raised {exc.reason.split(':', 1)[0]}", str(exc)
    except ProgramCrashed as exc:
        result.reason, result.error = "sandbox: program crashed", str(exc)
    if result.reason is None:
        result.success, result.reason = suite.check(env, episode)
        result.error = result.reason
    result.api_failures = list(api.failures)
    result.queries = list(api.queries)
    result.steps, result.seconds = env.steps, time.monotonic() - start
    return result


def failed(episode: Episode, variant: str, reason: str, error: str) -> EpisodeResult:
    """The result of an episode whose program could not even be made (e.g. generation failed)."""
    return EpisodeResult(episode.task, episode.seed, variant, episode.instruction(variant), False, reason, error, None)
