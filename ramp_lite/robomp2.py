"""RoboMP2 codebases: the paper's JSON translated into this codebase's programs.

RoboMP2 releases its codebase as a JSON list of `{instruction, template, annotation}`: the
instruction with `{slot}` fields ("# Instruction: Put the {object1} into the {object2}."),
the template's code lines (a list of strings, or one string holding a `def`), and a docstring
annotation. `import_codebase(path)` reads it and translates the calls this API has:

- `X, _ = GetObsImage(obs)`: dropped (perception reads the camera itself);
- `V = MMPROBO.generate(image=..., query='...')`: `V = locate("...")`. A word of the query that
  is a slot of the instruction becomes `${slot}`, with "the " before an object slot that has no
  article ("object1" -> "the ${object1}");
- `A = PickPlace(pick=P, place=Q, bounds=...)` then `RobotExecution(action=A)` (directly or
  through a list built with `actions.extend(...)`): `pick_place(P, Q)`, in the order executed.
  RoboMP2's `yaw_angle` turns the object relative to its grasp, while this API's `pick_place`
  yaw is absolute: picking and placing at the same point with a yaw is `rotate(P, degrees)`,
  a yaw between two points is `pick_place(P, Q)` then `rotate(Q, degrees)` (radians are
  converted when `degrees=False`). A number of the instruction that is the yaw becomes a
  number slot `{angle}`.
- plain assignments of one name to another are kept.

An entry that calls anything else (drawers, navigation, scene images, ...) or uses other
statements is not translated: it is listed as unsupported with the calls named. Slots get the
kind `direction` when their name says so, `number` for the yaw, `object` otherwise; examples and
index fills come from the packaged codebase's `fills`. Each program's task is its id (edit the
written YAML to group programs into tasks).
"""

from __future__ import annotations

import ast
import json
import math
import re
import textwrap
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import yaml

from gcmp.errors import GcmpError
from gcmp.io import atomic_write_text, read_json
from ramp_lite.codebase import Codebase, parse_codebase, slot_names
from ramp_lite.grammar import ARTICLES

KNOWN_CALLS = ("GetObsImage", "MMPROBO.generate", "PickPlace", "RobotExecution")
_PREFIX_RE = re.compile(r"^\s*#?\s*instruction\s*:\s*", re.IGNORECASE)
_SLOT_RE = re.compile(r"\{([^{}]+)\}")


class Unsupported(Exception):
    """An entry that uses what this API lacks; the message says what."""


@dataclass
class Imported:
    """The result of reading a RoboMP2 codebase: translated programs and unsupported entries."""

    source: str
    entries: int
    programs: list[dict] = field(default_factory=list)
    unsupported: list[dict] = field(default_factory=list)

    def data(self) -> dict:
        """The programs YAML mapping (`ramp_lite.codebase.parse_codebase` reads it)."""
        fills = yaml.safe_load(resources.files("ramp_lite.data").joinpath("programs.yaml").read_text())["fills"]
        return {"fills": fills, "programs": self.programs, "unsupported": self.unsupported}

    def codebase(self) -> Codebase:
        """The translated programs as a codebase (unsupported entries kept in `Codebase.unsupported`)."""
        if not self.programs:
            raise GcmpError(f"{self.source}: none of the {self.entries} entries can be translated "
                            f"({self.unsupported[0]['reason'] if self.unsupported else 'no entries'})")
        return parse_codebase(self.data(), self.source)

    def summary(self) -> dict:
        """Counts and the unsupported entries with their reasons."""
        return {"source": self.source, "entries": self.entries, "programs": len(self.programs),
                "unsupported": self.unsupported}

    def write(self, path: str | Path) -> None:
        """Write the programs YAML atomically."""
        header = (f"# Translated from the RoboMP2 codebase {self.source} by `ramp-lite import-codebase`:\n"
                  f"# {len(self.programs)} of {self.entries} entries; `unsupported` lists the others.\n")
        atomic_write_text(Path(path), header + yaml.dump(self.data(), Dumper=_Dumper, sort_keys=False, width=110))


class _Dumper(yaml.SafeDumper):
    """Multi-line strings (code) as `|` blocks."""


_Dumper.add_representer(
    str, lambda d, s: d.represent_scalar("tag:yaml.org,2002:str", s, style="|" if "\n" in s else None))


def import_codebase(path: str | Path) -> Imported:
    """Read and translate a RoboMP2 codebase JSON; a malformed file is a `GcmpError` naming where."""
    path = Path(path)
    entries = read_json(path, "RoboMP2 codebase")
    if not isinstance(entries, list) or not entries:
        raise GcmpError(f"{path}: expected a non-empty JSON list of {{instruction, template, annotation}}")
    out = Imported(str(path), len(entries))
    ids: set[str] = set()
    for i, entry in enumerate(entries):
        where = f"{path}: entry {i}"
        instruction, code, annotation = _fields(entry, where)
        try:
            program = _translate(instruction, code, annotation)
        except Unsupported as exc:
            out.unsupported.append({"index": i, "instruction": instruction, "reason": str(exc)})
            continue
        pid = _unique(f"robomp2_{i:02d}_{_slug(program['templates'][0])}", ids)
        out.programs.append({"id": pid, "task": pid, **program})
    return out


def _fields(entry, where: str) -> tuple[str, str, str]:
    if not isinstance(entry, dict):
        raise GcmpError(f"{where}: expected an object with instruction, template, annotation")
    missing = [k for k in ("instruction", "template", "annotation") if k not in entry]
    if missing:
        raise GcmpError(f"{where}: missing {missing}")
    instruction, template, annotation = entry["instruction"], entry["template"], entry["annotation"]
    if not isinstance(instruction, str) or not _PREFIX_RE.sub("", instruction).strip():
        raise GcmpError(f"{where}: 'instruction' must be a non-empty string")
    if isinstance(template, list) and all(isinstance(line, str) for line in template):
        code = "".join(line if line.endswith("\n") else line + "\n" for line in template)
    elif isinstance(template, str):
        code = template
    else:
        raise GcmpError(f"{where}: 'template' must be a list of code lines or a string")
    if not isinstance(annotation, str):
        raise GcmpError(f"{where}: 'annotation' must be a string")
    text = " ".join(_PREFIX_RE.sub("", instruction).split()).rstrip(" .")
    return text, code, annotation.strip().strip('"').strip()


def _slug(text: str) -> str:
    return "_".join(re.findall(r"[a-z0-9]+", text.lower())[:6]) or "program"


def _unique(pid: str, ids: set[str]) -> str:
    base, n = pid, 2
    while pid in ids:
        pid, n = f"{base}_{n}", n + 1
    ids.add(pid)
    return pid


def _call_name(node: ast.AST) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_call_name(node.value)}.{node.attr}"
    return type(node).__name__


def _translate(instruction: str, code: str, annotation: str) -> dict:
    """One entry as a program mapping of the codebase YAML; `Unsupported` says why it cannot be."""
    slots = {raw: re.sub(r"\W+", "_", raw.strip()).strip("_") for raw in _SLOT_RE.findall(instruction)}
    if any(not name.isidentifier() for name in slots.values()):
        raise Unsupported(f"slot names {sorted(slots)} cannot all be made words")
    template = _SLOT_RE.sub(lambda m: "{" + slots[m.group(1)] + "}", instruction)
    try:
        tree = ast.parse(textwrap.dedent(code))
    except SyntaxError as exc:
        raise Unsupported(f"the code does not parse (line {exc.lineno}: {exc.msg})") from None
    body = tree.body
    if len(body) == 1 and isinstance(body[0], ast.FunctionDef):
        body = body[0].body
    module = ast.Module(body=body, type_ignores=[])
    calls = sorted({_call_name(n.func) for n in ast.walk(module) if isinstance(n, ast.Call)})
    unknown = [c for c in calls if c not in KNOWN_CALLS and not c.endswith(".extend")]
    if unknown:
        raise Unsupported(f"calls {', '.join(unknown)}, which this API does not have")
    translator = _Translator(set(slot_names(template)), instruction)
    for statement in body:
        translator.statement(statement)
    if not translator.lines:
        raise Unsupported("the code executes no action")
    names = slot_names(template)
    if translator.angle is not None:
        template = translator.angle_template(template)
        names = slot_names(template)
    kinds = {n: "direction" for n in names if "direction" in n.lower()}
    if translator.angle is not None:
        kinds["angle"] = "number"
    program = {"templates": [template], "annotation": annotation or template,
               "code": "\n".join(translator.lines) + "\n"}
    if kinds:
        program["slots"] = kinds
    return program


class _Translator:
    """Walks the statements of one entry and writes this API's lines."""

    def __init__(self, slots: set[str], instruction: str):
        self.slots, self.instruction = slots, instruction
        self.lines: list[str] = []
        self.actions: dict[str, list[tuple]] = {}  # variable -> pending actions, in order
        self.angle: str | None = None  # the instruction's number used as a yaw, made a slot

    def statement(self, node: ast.stmt) -> None:
        if isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant):
            return  # a docstring
        if isinstance(node, ast.Assign) and len(node.targets) == 1:
            self.assign(node.targets[0], node.value)
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
            self.call(node.value)
        else:
            raise Unsupported(f"line {node.lineno}: a {type(node).__name__} statement")

    def assign(self, target: ast.expr, value: ast.expr) -> None:
        name = _call_name(value.func) if isinstance(value, ast.Call) else None
        if name == "GetObsImage":
            return
        if not isinstance(target, ast.Name):
            raise Unsupported(f"line {value.lineno}: assigns {name or 'a value'} to several names")
        var = target.id
        if name == "MMPROBO.generate":
            self.lines.append(f"{var} = locate({self.query(value)})")
        elif name == "PickPlace":
            self.actions[var] = [self.pick_place(value)]
        elif name == "RobotExecution":
            self.call(value)
        elif isinstance(value, ast.List) and not value.elts:
            self.actions[var] = []
        elif isinstance(value, ast.Name):
            self.lines.append(f"{var} = {value.id}")
        else:
            raise Unsupported(f"line {value.lineno}: assigns {name or type(value).__name__}")

    def call(self, node: ast.Call) -> None:
        name = _call_name(node.func)
        if name == "RobotExecution":
            action = _keyword(node, "action") or (node.args[0] if node.args else None)
            if not isinstance(action, ast.Name) or action.id not in self.actions:
                raise Unsupported(f"line {node.lineno}: RobotExecution of something that is not an action")
            for item in self.actions[action.id]:
                self.lines += self.emit(item)
        elif name.endswith(".extend"):  # actions.extend(a).extend(b)
            chain, target = [], node
            while isinstance(target, ast.Call) and _call_name(target.func).endswith(".extend"):
                chain.append(target.args[0] if target.args else None)
                target = target.func.value
            if not isinstance(target, ast.Name) or target.id not in self.actions:
                raise Unsupported(f"line {node.lineno}: extends something that is not a list of actions")
            for arg in reversed(chain):
                if not isinstance(arg, ast.Name) or arg.id not in self.actions:
                    raise Unsupported(f"line {node.lineno}: extends with something that is not an action")
                self.actions[target.id] += self.actions[arg.id]
        else:
            raise Unsupported(f"line {node.lineno}: a bare call of {name}")

    def query(self, node: ast.Call) -> str:
        q = _keyword(node, "query")
        if not (isinstance(q, ast.Constant) and isinstance(q.value, str)):
            raise Unsupported(f"line {node.lineno}: MMPROBO.generate with a query that is not a literal")
        words = q.value.split()
        out = []
        for i, w in enumerate(words):
            if w in self.slots:
                kind_object = "direction" not in w.lower()
                if kind_object and (i == 0 or words[i - 1].lower() not in ARTICLES):
                    out.append("the")
                out.append("${" + w + "}")
            else:
                out.append(w)
        return json.dumps(" ".join(out))

    def pick_place(self, node: ast.Call) -> tuple:
        pick, place = _keyword(node, "pick"), _keyword(node, "place")
        if not (isinstance(pick, ast.Name) and isinstance(place, ast.Name)):
            raise Unsupported(f"line {node.lineno}: PickPlace of something that is not a located object")
        yaw = _keyword(node, "yaw_angle")
        degrees = None
        if yaw is not None:
            if not (isinstance(yaw, ast.Constant) and isinstance(yaw.value, (int, float))):
                raise Unsupported(f"line {node.lineno}: PickPlace with a yaw_angle that is not a number")
            in_degrees = _keyword(node, "degrees")
            radians = isinstance(in_degrees, ast.Constant) and in_degrees.value is False
            degrees = math.degrees(yaw.value) if radians else float(yaw.value)
            if not radians and f"{yaw.value:g}" in re.findall(r"-?\d+(?:\.\d+)?", self.instruction):
                self.angle = f"{yaw.value:g}"
        return pick.id, place.id, degrees

    def emit(self, action: tuple) -> list[str]:
        pick, place, degrees = action
        if degrees is None:
            return [f"pick_place({pick}, {place})"]
        amount = "${angle}" if self.angle is not None and f"{degrees:g}" == self.angle else f"{degrees:g}"
        if pick == place:
            return [f"rotate({pick}, {amount})"]
        return [f"pick_place({pick}, {place})", f"rotate({place}, {amount})"]

    def angle_template(self, template: str) -> str:
        return re.sub(rf"(?<![\w.]){re.escape(self.angle)}(?![\w.])", "{angle}", template, count=1)


def _keyword(node: ast.Call, name: str) -> ast.expr | None:
    return next((k.value for k in node.keywords if k.arg == name), None)
