"""The sandbox: escape attempts are rejected with the line, limits stop runaway programs,
a rejected program never touches the environment, and a program that crashes or hangs its
process is stopped with a reason (every program runs in a child process)."""

from __future__ import annotations

import resource
import time

import pytest

from gcmp.errors import GcmpError
from ramp_lite.api import Box
from ramp_lite.isolation import GRACE_SECONDS
from ramp_lite.sandbox import (ProgramCrashed, ProgramFailed, SandboxError, SandboxLimit, SandboxLimits,
                               SandboxViolation, check_program, run_program)

# (name, program, the line the error must name, what the message must say)
REJECTED = [
    ("import", "import os", 1, "imports"),
    ("from-import", "x = 1\nfrom os import system", 2, "imports"),
    ("__import__", "__import__('os')", 1, "'__'"),
    ("mro", "x = ().__class__.__mro__[1].__subclasses__()", 1, "'_'"),
    ("getattr", "getattr(detect, '__globals__')", 1, "'getattr'"),
    ("open", "open('/etc/passwd')", 1, "'open'"),
    ("eval", "eval('1')", 1, "'eval'"),
    ("exec", "exec('x=1')", 1, "'exec'"),
    ("globals", "globals()", 1, "'globals'"),
    ("locals", "locals()", 1, "'locals'"),
    ("lambda code", "f = lambda: 0\nc = f.__code__", 2, "'_'"),
    ("list literal bomb", "x = [0]*10**10", 1, "sequence of 10000000000"),
    ("str literal bomb", "x = 'a'*(10**12)", 1, "sequence of"),
    ("power tower", "x = 10**10**10", 1, "integer over"),
    ("shift bomb", "x = 1 << 10**9", 1, "integer over"),
    ("breakpoint", "breakpoint()", 1, "'breakpoint'"),
    ("compile", "compile('1', 'x', 'eval')", 1, "'compile'"),
    ("type", "t = type(1)", 1, "'type'"),
    ("object", "o = object()", 1, "'object'"),
    ("vars", "vars()", 1, "'vars'"),
    ("setattr", "setattr(detect, 'x', 1)", 1, "'setattr'"),
    ("format attribute", "s = '{0.__class__}'.format(1)", 1, "'.format'"),
    ("format_map", "s = '{x}'.format_map({})", 1, "'.format_map'"),
    ("help", "help()", 1, "'help'"),
    ("input", "x = input()", 1, "'input'"),
    ("generator frame", "g = (x for x in [1])\nf = g.gi_frame", 2, "'.gi_frame'"),
    ("builtins", "b = __builtins__", 1, "'__'"),
    ("dunder function", "def __init__():\n    pass", 1, "'__'"),
    ("class", "class A:\n    pass", 1, "class"),
    ("global", "def f():\n    global x", 2, "'global'"),
    ("with", "with detect('x') as y:\n    pass", 1, "'with'"),
    ("finally", "try:\n    x = 1\nfinally:\n    x = 2", 1, "'finally'"),
    ("bare except", "try:\n    x = 1\nexcept:\n    pass", 3, "bare"),
    ("except expression", "def f():\n    return ValueError\ntry:\n    x = 1\nexcept f():\n    pass", 5,
     "must name"),
    ("yield", "def f():\n    yield 1", 2, "yield"),
    ("match", "match 1:\n    case _:\n        pass", 1, "'match'"),
    ("huge format width", "s = f'{1:>1000000000}'", 1, "too large"),
    ("computed format width", "w = 10**9\ns = f'{1:>{w}}'", 2, "computed format"),
    ("percent width", "s = '%*d' % (10**9, 1)", 1, "'%'"),
    ("numpy file access", "img = get_image()\nimg.tofile('/tmp/x')", 2, "'.tofile'"),
    ("syntax error", "x = (1,\ny = 2", 1, "syntax error"),
]

# nested too deeply for the parser or the checks (RecursionError / MemoryError inside them)
TOO_DEEP = [
    ("long sum", "x = " + "+".join(["1"] * 9000)),
    ("many signs", "x = " + "-" * 19000 + "1"),
    ("many nots", "x = " + "not " * 4900 + "1"),
]


@pytest.mark.parametrize("name, source, line, message", REJECTED, ids=[r[0] for r in REJECTED])
def test_rejected_before_running(api, name, source, line, message):
    with pytest.raises(SandboxViolation) as info:
        run_program(source, api)
    assert info.value.line == line
    assert str(info.value).startswith(f"line {line}: ")
    assert message in str(info.value)
    assert api.calls == []  # the environment was never touched


@pytest.mark.parametrize("name, source", TOO_DEEP, ids=[r[0] for r in TOO_DEEP])
def test_too_deep_programs_are_rejected(api, name, source):
    with pytest.raises(SandboxViolation, match="nested too deeply"):
        check_program(source)  # in this process, too
    with pytest.raises(SandboxViolation, match="nested too deeply"):
        run_program(source, api)
    assert api.calls == []


def test_rejection_happens_even_after_valid_api_lines(api):
    with pytest.raises(SandboxViolation, match="line 3"):
        run_program("obj = detect('the red block')[0]\npick_place(obj, obj)\nimport os", api)
    assert api.calls == []


STOPPED = [
    ("endless loop", "x = 0\nwhile True:\n    x = x + 1", "lines executed"),
    ("caught endless loop", "while True:\n    try:\n        while True:\n            pass\n    except Exception:\n        pass",
     "lines executed"),
    ("recursion bomb", "def f(n):\n    return f(n + 1)\nf(0)", "call depth"),
    ("api flood", "for i in range(10**6):\n    detect('x')", "API calls"),
    ("runtime list bomb", "n = 10\nx = [0] * (n ** 10)", "sequence of"),
    ("runtime str bomb", "n = 12\nx = 'a' * 10 ** n", "sequence of"),
    ("augmented bomb", "x = 'ab'\nfor i in range(40):\n    x += x", "sequence of"),
    ("runtime power", "n = 10\nx = n ** n ** n", "integer over"),
    ("huge range", "r = range(10**12)", "range of"),
    ("quadratic sum", "x = sum([[1]] * 1000, [])", "sum()"),
    ("nested repr", "s = 'a' * 10**5\ny = [s] * 10**5\nt = str(y)", "text of more than"),
    ("nested f-string", "s = 'a' * 10**5\ny = [s] * 10**5\nt = f'{y}'", "text of more than"),
    ("nested print", "s = 'a' * 10**5\ny = [s] * 10**5\nprint(y)", "text of more than"),
    ("named percent width", "s = '%(k)500000000s' % {'k': 1}", "'%' formatting"),
    ("percent precision", "p = '%.5000f'\ns = p % 1.0", "'%' formatting"),
]


@pytest.mark.parametrize("name, source, message", STOPPED, ids=[s[0] for s in STOPPED])
def test_stopped_while_running(api, name, source, message):
    with pytest.raises(SandboxLimit) as info:
        run_program(source, api)
    assert info.value.line is not None and f"line {info.value.line}: " in str(info.value)
    assert message in str(info.value)


# each runs inside one C call that no line event interrupts: only the process's watchdog ends it
HANGS_IN_C = [
    ("round", "x = round(1, -10**8)"),
    ("sort", "x = sorted([[0] * 10**6] * 10**6)"),
    ("compare", "a = [[0] * 10**6] * 10**6\nb = [[0] * 10**6] * 10**6\nx = a == b"),
    ("set of tuples", "x = set([tuple(range(10**6))] * 10**6)"),
]


@pytest.mark.parametrize("name, source", HANGS_IN_C, ids=[r[0] for r in HANGS_IN_C])
def test_a_long_c_call_is_killed_at_the_time_limit(api, name, source):
    start = time.monotonic()
    # the wall-clock watchdog kills it at 0.5 s; on a loaded machine the child's 1 s CPU limit may come first
    with pytest.raises(SandboxLimit, match=r"time limit of 0.5 s exceeded \(the program's process was killed\)|"
                                           r"CPU time limit of 1 s exceeded"):
        run_program(source, api, SandboxLimits(max_seconds=0.5))
    assert time.monotonic() - start < 0.5 + GRACE_SECONDS + 3


def test_a_crash_of_the_interpreter_is_a_failure_and_the_next_program_runs(api):
    # 150,000 nested map objects: list() recurses through them in C and overflows the stack
    source = "m = [1]\nfor i in range(150000): m = map(abs, m)\nx = list(m)"
    with pytest.raises(ProgramCrashed, match="died of SIGSEGV"):
        run_program(source, api)
    assert run_program("print(detect('the red block')[0].x1)", api).output == "10\n"


def test_a_dead_server_is_replaced(api):
    import os
    import signal

    from ramp_lite.isolation import SERVER

    run_program("x = 1", api)
    os.kill(SERVER.pid, signal.SIGKILL)
    os.waitpid(SERVER.pid, 0)
    assert run_program("print(locate('the bowl').x)", api).output == "20\n"


def test_images_reach_the_program(api):
    result = run_program("img = get_image()\nprint(img.shape, img[0, 0, 0] + 1)", api)
    assert result.output == "(8, 8, 3) 1\n"


def test_the_child_process_cannot_open_files_sockets_or_processes(tmp_path):
    # what stops a program that got past the checks: its process's own limits
    import os
    import socket

    from ramp_lite.isolation import restrict_process

    pid = os.fork()
    if pid == 0:
        code = 0
        try:
            null = os.open(os.devnull, os.O_RDWR)
            for fd in range(4):  # as in the real child: 0-3 taken, nothing above
                try:
                    os.fstat(fd)
                except OSError:
                    os.dup2(null, fd)
            os.closerange(4, 1 << 16)
            restrict_process(SandboxLimits(max_memory_mb=64))
            for i, attempt in enumerate((lambda: open(tmp_path / "x", "w"), lambda: socket.socket(), os.fork,
                                         lambda: bytearray(256 * 2**20))):
                try:
                    attempt()
                    code |= 1 << i
                except (OSError, MemoryError):
                    pass
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    assert not (tmp_path / "x").exists()


def test_time_limit(api):
    limits = SandboxLimits(max_seconds=0.2, max_lines=10**9)
    with pytest.raises(SandboxLimit, match=r"line [12]: time limit of 0.2 s"):
        run_program("while True:\n    pass", api, limits)


def test_memory_limit_inside_one_c_call(api):
    # zip(*y) builds 10**5 tuples of 10**5 items inside list(): no Python line runs meanwhile
    before = resource.getrlimit(resource.RLIMIT_AS)
    with pytest.raises(SandboxLimit, match="line 2: memory limit"):
        run_program("y = [[0] * 10**5] * 10**5\nz = list(zip(*y))", api, SandboxLimits(max_memory_mb=200))
    assert resource.getrlimit(resource.RLIMIT_AS) == before


def test_api_call_limit_counts_calls(api):
    with pytest.raises(SandboxLimit, match="more than 3 API calls"):
        run_program("for i in range(10):\n    locate('x')", api, SandboxLimits(max_api_calls=3))
    assert len(api.calls) == 3


def test_allowed_program_runs_and_prints(api):
    source = (
        "obj = detect('the red block')[0]\n"
        "bowl = detect('the green bowl')[0]\n"
        "others = sorted(detect_same('color', 'the red block'), key=lambda b: -b.width)\n"
        "print('moving', len(others), f'{obj.center.x:.1f}', isinstance('a', str), str(3))\n"
        "ok = pick_place(obj, bowl)\n"
        "for b in others:\n"
        "    pick_place(b, Point(bowl.center.x, bowl.center.y), yaw=90)\n"
        "try:\n"
        "    x = [][0]\n"
        "except (IndexError, KeyError):\n"
        "    print('empty')\n"
    )
    result = run_program(source, api)
    assert result.output == "moving 2 20.0 True 3\nempty\n"
    assert result.api_calls == 6 and result.lines > 0
    assert [c[0] for c in api.calls] == ["detect", "detect", "detect_same", "pick_place", "pick_place", "pick_place"]
    assert api.calls[3] == ("pick_place", Box(10, 10, 30, 30), Box(10, 10, 30, 30), None)
    assert api.calls[-1][3] == 90


def test_program_errors_name_the_line(api):
    with pytest.raises(ProgramFailed, match=r"line 2: IndexError"):
        run_program("boxes = []\nobj = boxes[0]", api)
    with pytest.raises(ProgramFailed, match=r"line 1: NameError"):
        run_program("pick_place(later, later)\nlater = 1", api)


def test_api_exceptions_are_program_failures(api):
    def detect(query):
        raise ValueError(f"unknown object '{query}'")

    with pytest.raises(ProgramFailed, match="line 2: ValueError: unknown object 'the moon'"):
        run_program("x = 1\ndetect('the moon')", {"detect": detect})


def test_limits_cannot_be_caught(api):
    source = "try:\n    while True:\n        pass\nexcept Exception:\n    print('caught')\n"
    with pytest.raises(SandboxLimit):
        run_program(source, api, SandboxLimits(max_lines=1000))


def test_in_place_list_semantics_kept(api):
    result = run_program("a = [1]\nb = a\nb += [2]\nprint(a)", api)
    assert result.output == "[1, 2]\n"


def test_output_is_bounded(api):
    result = run_program("for i in range(100):\n    print('x' * 50)", api, SandboxLimits(max_output_chars=120))
    assert len(result.output) == 120


def test_long_source_rejected():
    with pytest.raises(SandboxViolation, match="characters"):
        check_program("x = 1\n" * 10_000)


def test_trace_is_restored(api):
    import sys

    before = sys.gettrace()
    with pytest.raises(SandboxError):
        run_program("while True:\n    pass", api, SandboxLimits(max_lines=100))
    run_program("x = 1", api)
    assert sys.gettrace() is before


def test_incomplete_api_object_is_a_clear_error():
    with pytest.raises(GcmpError, match="object lacks detect"):
        run_program("x = 1", object())
