"""Checked execution of generated programs against the robot API.

`run_program(source, api)` runs a program in a child process (`ramp_lite.isolation`:
OS limits on CPU time, memory, files and processes, a wall-clock watchdog) that
proxies the API calls to this process, where the environment and the perceptor
stay. Inside the child, the program is first checked (`check_program`), so a
program that breaks a rule never runs and the environment is never touched. The
rules:

- plain Python only: no imports, classes, `global`/`nonlocal`, `with`, `try/finally`,
  bare `except:`, `match`, generators (`yield`) or `async`;
- names: the API's functions (`ramp_lite.api.API_NAMES`), the `Box`/`Point` types, the
  safe builtins of `SAFE_BUILTINS` and the program's own variables; nothing that
  starts with `__` (`exec`, `eval`, `open`, `getattr`, `globals`, `type`, ... are simply
  not there);
- attributes: only those of `ALLOWED_ATTRIBUTES` (box and point fields, a few list,
  dict and str methods); none starting with `_`;
- literal arithmetic that would build a huge number or sequence (`10**10**10`,
  `[0]*10**10`) is rejected before running; so is a program nested too deeply to
  parse or check (`1+1+...+1` with thousands of terms).

While it runs (`run_in_process`, what the child executes), a trace function counts
lines and checks the wall time and the call depth; `+`, `*`, `**`, `<<`, `%` (also
`+=`, ...) check the size of what they build, `range`, `str`, `print` and f-strings
the size of their input, and every API call is counted. A violation raises a
`SandboxError` naming the line: a `SandboxViolation` (rejected before running), a
`SandboxLimit` (stopped while running), a `ProgramFailed` (the program raised) or a
`ProgramCrashed` (its process died). Limits stop the program with an exception it
cannot catch (`except Exception` does not see it); what these checks cannot see
(one C call that runs for minutes or allocates gigabytes, a crash of the
interpreter) the child process's OS limits and watchdog end.
"""

from __future__ import annotations

import ast
import builtins
import io
import operator
import re
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from gcmp.errors import GcmpError
from ramp_lite.api import API_NAMES, BOX_ATTRIBUTES, POINT_ATTRIBUTES, Box, Point

PROGRAM_FILENAME = "<ramp-program>"

SAFE_BUILTINS: tuple[str, ...] = (
    "abs", "all", "any", "bool", "dict", "divmod", "enumerate", "filter", "float", "int", "isinstance",
    "len", "list", "map", "max", "min", "print", "range", "reversed", "round", "set", "sorted", "str",
    "sum", "tuple", "zip", "True", "False", "None",
    "Exception", "ValueError", "IndexError", "KeyError", "TypeError", "RuntimeError", "ZeroDivisionError",
)
API_TYPES: dict[str, type] = {"Box": Box, "Point": Point}
ALLOWED_ATTRIBUTES: frozenset[str] = frozenset(
    BOX_ATTRIBUTES + POINT_ATTRIBUTES
    + ("append", "pop", "insert", "remove", "index", "count", "sort", "reverse")  # list
    + ("items", "keys", "values", "get")  # dict
    + ("lower", "upper", "strip", "split", "startswith", "endswith", "title")  # str
    + ("shape",)  # the image array of get_image()
)
_FORBIDDEN_NODES: dict[type, str] = {
    ast.Import: "imports are not allowed",
    ast.ImportFrom: "imports are not allowed",
    ast.Global: "'global' is not allowed",
    ast.Nonlocal: "'nonlocal' is not allowed",
    ast.ClassDef: "class definitions are not allowed",
    ast.AsyncFunctionDef: "async code is not allowed",
    ast.AsyncFor: "async code is not allowed",
    ast.AsyncWith: "async code is not allowed",
    ast.Await: "async code is not allowed",
    ast.Yield: "generators ('yield') are not allowed",
    ast.YieldFrom: "generators ('yield') are not allowed",
    ast.With: "'with' is not allowed",
    ast.Match: "'match' is not allowed",
}
_GUARDED_OPS: dict[type, str] = {ast.Add: "+", ast.Mult: "*", ast.Pow: "**", ast.LShift: "<<", ast.Mod: "%"}
_BINARY = {"+": operator.add, "*": operator.mul, "**": operator.pow, "<<": operator.lshift, "%": operator.mod}
_INPLACE = {"+": operator.iadd, "*": operator.imul, "**": operator.ipow, "<<": operator.ilshift,
            "%": operator.imod}
# a '*' or a width/precision of 4+ digits after '%' and an optional '(key)': '%(k)500000000s'
_PERCENT_WIDTH_RE = re.compile(r"%(\([^)]*\))?[-+ #0]*(\*|[0-9]{4,}|[0-9]*\.(\*|[0-9]{4,}))")
_SEQUENCES = (str, bytes, list, tuple)


@dataclass
class SandboxLimits:
    """Bounds on one program run.

    Args:
        max_seconds: wall time of the whole run, API calls included.
        max_lines: executed lines (loop iterations count each time).
        max_api_calls: calls of API functions.
        max_depth: nesting of the program's own function calls.
        max_items: longest string or sequence one operation may build, and largest text
            `str`/`print`/f-strings may produce.
        max_int_bits: largest integer `*`, `**` and `<<` may build.
        max_memory_mb: address space the program's process may add to what it starts with
            (RLIMIT_AS); over it, an allocation fails with MemoryError.
        max_output_chars: printed text kept (the rest is dropped).
        max_source_chars: longest program accepted.
    """

    max_seconds: float = 20.0
    max_lines: int = 200_000
    max_api_calls: int = 200
    max_depth: int = 50
    max_items: int = 1_000_000
    max_int_bits: int = 65_536
    max_memory_mb: float = 1024.0
    max_output_chars: int = 100_000
    max_source_chars: int = 20_000


class SandboxError(GcmpError):
    """A program broke a rule or failed; `line` is its line (None when unknown)."""

    def __init__(self, reason: str, line: int | None = None):
        super().__init__(f"line {line}: {reason}" if line else reason)
        self.reason, self.line = reason, line


class SandboxViolation(SandboxError):
    """The static check rejected the program; it did not run."""


class SandboxLimit(SandboxError):
    """The program was stopped: time, lines, API calls, depth, size or memory."""


class ProgramFailed(SandboxError):
    """The program raised an exception."""


class ProgramCrashed(SandboxError):
    """The program's process died without an answer (a crash inside the interpreter, a signal)."""


@dataclass
class ExecutionResult:
    """What a finished run did."""

    api_calls: int
    lines: int
    seconds: float
    output: str


class _Halt(BaseException):
    """Stops a program; a BaseException so that `except Exception` in the program cannot catch it."""

    def __init__(self, error: SandboxLimit):
        super().__init__(str(error))
        self.error = error


# ----------------------------------------------------------------------------- static check

def check_program(source: str, names: tuple[str, ...] = API_NAMES,
                  limits: SandboxLimits | None = None) -> ast.Module:
    """Parse and check `source`; the checked tree, or `SandboxViolation` naming the line."""
    limits = limits or SandboxLimits()
    if len(source) > limits.max_source_chars:
        raise SandboxViolation(f"program is {len(source)} characters, more than {limits.max_source_chars}")
    try:
        tree = ast.parse(source, filename=PROGRAM_FILENAME)
        _Checker(set(names) | set(API_TYPES) | set(SAFE_BUILTINS), limits).check(tree)
    except SyntaxError as exc:
        raise SandboxViolation(f"syntax error: {exc.msg}", exc.lineno) from None
    except (RecursionError, MemoryError):
        # the parser and the checks recurse over the tree: `1+1+...` with 9,000 terms is 9,000 deep
        raise SandboxViolation("the program is nested too deeply to be checked "
                               "(a very long chain of operators or brackets)") from None
    return tree


def _defined_names(tree: ast.AST) -> set[str]:
    defined: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and isinstance(node.ctx, (ast.Store, ast.Del)):
            defined.add(node.id)
        elif isinstance(node, ast.FunctionDef):
            defined.add(node.name)
        elif isinstance(node, ast.arg):
            defined.add(node.arg)
        elif isinstance(node, ast.ExceptHandler) and node.name:
            defined.add(node.name)
    return defined


class _Checker(ast.NodeVisitor):
    def __init__(self, allowed: set[str], limits: SandboxLimits):
        self.allowed, self.limits = allowed, limits

    def check(self, tree: ast.Module) -> None:
        self.allowed = self.allowed | _defined_names(tree)
        self.visit(tree)

    def fail(self, node: ast.AST, reason: str) -> None:
        raise SandboxViolation(reason, getattr(node, "lineno", None))

    def generic_visit(self, node: ast.AST) -> None:
        reason = _FORBIDDEN_NODES.get(type(node))
        if reason:
            self.fail(node, reason)
        super().generic_visit(node)

    def visit_Try(self, node: ast.Try) -> None:
        if node.finalbody:
            self.fail(node, "'finally' is not allowed")
        for handler in node.handlers:
            if handler.type is None:
                self.fail(handler, "a bare 'except:' is not allowed (name the exception, e.g. 'except ValueError:')")
            # Only names: an expression here would run while a stopped program unwinds.
            kinds = handler.type.elts if isinstance(handler.type, ast.Tuple) else [handler.type]
            if not all(isinstance(k, ast.Name) for k in kinds):
                self.fail(handler, "'except' must name exception classes (e.g. 'except (ValueError, KeyError):')")
        self.generic_visit(node)

    visit_TryStar = visit_Try

    def visit_Name(self, node: ast.Name) -> None:
        if node.id.startswith("__"):
            self.fail(node, f"names starting with '__' are not allowed ('{node.id}')")
        if isinstance(node.ctx, ast.Load) and node.id not in self.allowed:
            self.fail(node, f"name '{node.id}' is not allowed (only the robot API, plain builtins and "
                            "the program's own variables)")

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        if node.name.startswith("__"):
            self.fail(node, f"names starting with '__' are not allowed ('{node.name}')")
        self.generic_visit(node)

    def visit_arg(self, node: ast.arg) -> None:
        if node.arg.startswith("__"):
            self.fail(node, f"names starting with '__' are not allowed ('{node.arg}')")

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if node.attr.startswith("_"):
            self.fail(node, f"attribute names starting with '_' are not allowed ('.{node.attr}')")
        if node.attr not in ALLOWED_ATTRIBUTES:
            self.fail(node, f"attribute '.{node.attr}' is not allowed (allowed: {', '.join(sorted(ALLOWED_ATTRIBUTES))})")
        self.generic_visit(node)

    def visit_FormattedValue(self, node: ast.FormattedValue) -> None:
        spec = node.format_spec
        if spec is not None:
            if any(isinstance(part, ast.FormattedValue) for part in ast.walk(spec)):
                self.fail(node, "computed format specifications ('{x:{width}}') are not allowed")
            for part in ast.walk(spec):
                if isinstance(part, ast.Constant) and isinstance(part.value, str):
                    digits = "".join(c if c.isdigit() else " " for c in part.value).split()
                    if any(len(d) > 3 for d in digits):
                        self.fail(node, f"format width or precision too large ('{part.value}')")
        self.generic_visit(node)

    def visit_BinOp(self, node: ast.BinOp) -> None:
        try:
            _fold(node, self.limits)
        except _NotConstant:
            pass
        except _Halt as halt:
            self.fail(node, halt.error.reason)
        self.generic_visit(node)


class _NotConstant(Exception):
    pass


def _fold(node: ast.AST, limits: SandboxLimits) -> Any:
    """The value of a literal-only expression, computed with the run-time size checks."""
    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bytes)):
        return node.value
    if isinstance(node, (ast.List, ast.Tuple)):
        return [_fold(e, limits) for e in node.elts]
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        value = _fold(node.operand, limits)
        if not isinstance(value, (int, float)):
            raise _NotConstant
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.BinOp):
        left, right = _fold(node.left, limits), _fold(node.right, limits)
        symbol = _GUARDED_OPS.get(type(node.op))
        if symbol is None:
            raise _NotConstant
        _check_op(symbol, left, right, limits, line=getattr(node, "lineno", None))
        try:
            return _BINARY[symbol](left, right)
        except Exception:
            raise _NotConstant from None
    raise _NotConstant


# ----------------------------------------------------------------------------- run-time guards

def _check_op(symbol: str, a: Any, b: Any, limits: SandboxLimits, line: int | None) -> None:
    """Raise `_Halt` when `a <symbol> b` would build something over the limits."""
    if symbol == "*":
        for seq, n in ((a, b), (b, a)):
            if isinstance(seq, _SEQUENCES) and isinstance(n, int) and len(seq) * n > limits.max_items:
                raise _Halt(SandboxLimit(f"'*' would build a sequence of {len(seq) * n} items "
                                         f"(limit {limits.max_items})", line))
        if isinstance(a, int) and isinstance(b, int) and a.bit_length() + b.bit_length() > limits.max_int_bits:
            raise _Halt(SandboxLimit(f"'*' would build an integer over {limits.max_int_bits} bits", line))
    elif symbol == "+":
        if isinstance(a, _SEQUENCES) and isinstance(b, _SEQUENCES) and len(a) + len(b) > limits.max_items:
            raise _Halt(SandboxLimit(f"'+' would build a sequence of {len(a) + len(b)} items "
                                     f"(limit {limits.max_items})", line))
    elif symbol == "**":
        if isinstance(a, int) and isinstance(b, int) and b > 0 and abs(a) > 1:
            if b * (abs(a).bit_length() - 1) > limits.max_int_bits:
                raise _Halt(SandboxLimit(f"'**' would build an integer over {limits.max_int_bits} bits", line))
    elif symbol == "%":
        if isinstance(a, (str, bytes)) and _PERCENT_WIDTH_RE.search(a if isinstance(a, str) else a.decode("latin-1")):
            raise _Halt(SandboxLimit("'%' formatting with a '*' or very large width is not allowed", line))
    elif symbol == "<<":
        if isinstance(a, int) and isinstance(b, int) and a and a.bit_length() + b > limits.max_int_bits:
            raise _Halt(SandboxLimit(f"'<<' would build an integer over {limits.max_int_bits} bits", line))


def _text_size(obj: Any, budget: int) -> int:
    """A lower bound of len(str(obj)) that stops counting once over `budget`."""
    total, stack = 0, [obj]
    while stack and total <= budget:
        item = stack.pop()
        if isinstance(item, (str, bytes)):
            total += len(item) + 2
        elif isinstance(item, (list, tuple, set, frozenset)):
            total += 2 + 2 * len(item)
            stack.extend(item)
        elif isinstance(item, dict):
            total += 2 + 4 * len(item)
            stack.extend(item.keys())
            stack.extend(item.values())
        else:
            total += 8
    return total


class _Transformer(ast.NodeTransformer):
    """Route size-changing operators and f-string values through the guards."""

    def visit_BinOp(self, node: ast.BinOp) -> ast.AST:
        self.generic_visit(node)
        symbol = _GUARDED_OPS.get(type(node.op))
        if symbol is None:
            return node
        call = ast.Call(ast.Name("__ramp_binop", ast.Load()), [ast.Constant(symbol), node.left, node.right], [])
        return ast.copy_location(call, node)

    def visit_AugAssign(self, node: ast.AugAssign) -> ast.AST:
        self.generic_visit(node)
        symbol = _GUARDED_OPS.get(type(node.op))
        if symbol is None:
            return node
        # `t op= v` becomes `t = __ramp_inplace(op, t, v)`; the in-place operator keeps list
        # semantics, sub-expressions of a subscript/attribute target are evaluated twice.
        load = _as_load(node.target)
        call = ast.Call(ast.Name("__ramp_inplace", ast.Load()), [ast.Constant(symbol), load, node.value], [])
        return ast.copy_location(ast.Assign([node.target], ast.copy_location(call, node)), node)

    def visit_FormattedValue(self, node: ast.FormattedValue) -> ast.AST:
        self.generic_visit(node)
        node.value = ast.copy_location(ast.Call(ast.Name("__ramp_text", ast.Load()), [node.value], []), node.value)
        return node


def _as_load(target: ast.expr) -> ast.expr:
    clone = ast.parse(ast.unparse(target), mode="eval").body
    return ast.copy_location(clone, target)


class _Run:
    """The state of one run: counters, guards, the trace function and the namespace."""

    def __init__(self, api: Mapping[str, Callable[..., Any]], limits: SandboxLimits):
        self.limits = limits
        self.lines = 0
        self.api_calls = 0
        self.output = io.StringIO()
        self.start = time.monotonic()
        self.deadline = self.start + limits.max_seconds
        self.namespace = self._namespace(api)

    # -- namespace
    def _namespace(self, api: Mapping[str, Callable[..., Any]]) -> dict[str, Any]:
        safe = {name: getattr(builtins, name) for name in SAFE_BUILTINS}
        safe.update(range=self._range, str=_guarded_str(self._text), print=self._print, sum=self._sum)
        namespace: dict[str, Any] = {"__builtins__": safe, **API_TYPES}
        namespace.update({name: self._counted(name, fn) for name, fn in api.items()})
        namespace.update(__ramp_binop=self._binop, __ramp_inplace=self._inplace, __ramp_text=self._text)
        return namespace

    def _counted(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def call(*args: Any, **kwargs: Any) -> Any:
            self.api_calls += 1
            if self.api_calls > self.limits.max_api_calls:
                raise _Halt(SandboxLimit(f"more than {self.limits.max_api_calls} API calls ({name})", _caller_line()))
            result = fn(*args, **kwargs)
            self._check_time(_caller_line())
            return result
        call.__name__ = name
        return call

    # -- guards
    def _binop(self, symbol: str, a: Any, b: Any) -> Any:
        _check_op(symbol, a, b, self.limits, _caller_line())
        return _BINARY[symbol](a, b)

    def _inplace(self, symbol: str, a: Any, b: Any) -> Any:
        _check_op(symbol, a, b, self.limits, _caller_line())
        return _INPLACE[symbol](a, b)

    def _text(self, value: Any) -> Any:
        if _text_size(value, self.limits.max_items) > self.limits.max_items:
            raise _Halt(SandboxLimit(f"text of more than {self.limits.max_items} characters", _caller_line()))
        return value

    def _range(self, *args: Any) -> range:
        r = range(*args)
        if len(r) > self.limits.max_items:
            raise _Halt(SandboxLimit(f"range of {len(r)} items (limit {self.limits.max_items})", _caller_line()))
        return r

    def _sum(self, iterable: Any, start: Any = 0) -> Any:
        if not isinstance(start, (int, float)):  # sum(lists, []) is quadratic work inside C
            raise _Halt(SandboxLimit("sum() adds numbers only here; build lists with '+' or append",
                                     _caller_line()))
        return sum(iterable, start)

    def _print(self, *args: Any, sep: str = " ", end: str = "\n") -> None:
        for arg in args:
            self._text(arg)
        room = self.limits.max_output_chars - self.output.tell()
        if room > 0:
            self.output.write((sep.join(str(a) for a in args) + end)[:room])

    # -- tracing
    def _check_time(self, line: int | None) -> None:
        if time.monotonic() > self.deadline:
            raise _Halt(SandboxLimit(f"time limit of {self.limits.max_seconds:g} s exceeded", line))

    def trace(self, frame: Any, event: str, arg: Any) -> Any:
        if frame.f_code.co_filename != PROGRAM_FILENAME:
            return None
        depth, f = 0, frame
        while f is not None:
            depth += f.f_code.co_filename == PROGRAM_FILENAME
            f = f.f_back
        if depth > self.limits.max_depth:
            raise _Halt(SandboxLimit(f"call depth over {self.limits.max_depth} (runaway recursion?)", frame.f_lineno))
        return self._trace_lines

    def _trace_lines(self, frame: Any, event: str, arg: Any) -> Any:
        if event == "line":
            self.lines += 1
            if self.lines > self.limits.max_lines:
                raise _Halt(SandboxLimit(f"more than {self.limits.max_lines} lines executed (endless loop?)",
                                         frame.f_lineno))
            self._check_time(frame.f_lineno)
        return self._trace_lines


def _guarded_str(check: Callable[[Any], Any]) -> type:
    """A `str` whose constructor checks the size of the text first; isinstance(x, str) still works."""

    class _StrType(type):
        def __instancecheck__(cls, obj: Any) -> bool:
            return isinstance(obj, builtins.str)

        def __subclasscheck__(cls, sub: type) -> bool:
            return issubclass(sub, builtins.str)

    class GuardedStr(builtins.str, metaclass=_StrType):
        def __new__(cls, *args: Any, **kwargs: Any) -> builtins.str:
            if args:
                check(args[0])
            return builtins.str(*args, **kwargs)

    GuardedStr.__name__ = GuardedStr.__qualname__ = "str"
    return GuardedStr


def _caller_line() -> int | None:
    """The line of the innermost program frame on the stack."""
    frame = sys._getframe(1)
    while frame is not None and frame.f_code.co_filename != PROGRAM_FILENAME:
        frame = frame.f_back
    return frame.f_lineno if frame is not None else None


def api_functions(api: Any) -> dict[str, Callable[..., Any]]:
    """The functions of `api` (a `RobotAPI` or a name -> function mapping) by program name."""
    if isinstance(api, Mapping):
        return dict(api)
    missing = [name for name in API_NAMES if not callable(getattr(api, name, None))]
    if missing:
        raise GcmpError(f"robot API object {type(api).__name__} lacks {', '.join(missing)}")
    return {name: getattr(api, name) for name in API_NAMES}


def run_program(source: str, api: Any, limits: SandboxLimits | None = None) -> ExecutionResult:
    """Run `source` with the functions of `api` (a `RobotAPI` or a name -> function mapping) in a
    child process under OS limits (`ramp_lite.isolation`); the API functions run here.

    Raises `SandboxViolation` before running, `SandboxLimit`, `ProgramFailed` or
    `ProgramCrashed` while running."""
    from ramp_lite.isolation import run_isolated

    return run_isolated(source, api_functions(api), limits or SandboxLimits())


def run_in_process(source: str, api: Any, limits: SandboxLimits | None = None) -> ExecutionResult:
    """Check `source`, then run it with the functions of `api` in this process, under the trace
    and size guards only (what the child process of `run_program` executes: the memory bound and
    the guard against one endless C call are the child's OS limits)."""
    limits = limits or SandboxLimits()
    functions = api_functions(api)
    tree = check_program(source, tuple(functions), limits)
    try:
        code = compile(ast.fix_missing_locations(_Transformer().visit(tree)), PROGRAM_FILENAME, "exec")
    except (RecursionError, MemoryError):
        raise SandboxViolation("the program is nested too deeply to be compiled") from None
    run = _Run(functions, limits)
    previous = sys.gettrace()
    sys.settrace(run.trace)
    try:
        exec(code, run.namespace)  # noqa: S102 - the checked, guarded program
    except _Halt as halt:
        raise halt.error from None
    except MemoryError:
        raise SandboxLimit(f"memory limit of {limits.max_memory_mb:g} MiB exceeded",
                           _last_program_line(sys.exc_info()[2])) from None
    except RecursionError:
        raise SandboxLimit("recursion too deep", _last_program_line(sys.exc_info()[2])) from None
    except Exception as exc:
        tb = sys.exc_info()[2]
        raise ProgramFailed(f"{type(exc).__name__}: {exc}", _last_program_line(tb)) from None
    finally:
        sys.settrace(previous)
    return ExecutionResult(run.api_calls, run.lines, time.monotonic() - run.start, run.output.getvalue())


def _last_program_line(tb: Any) -> int | None:
    line = None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == PROGRAM_FILENAME:
            line = tb.tb_lineno
        tb = tb.tb_next
    return line
