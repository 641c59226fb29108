"""Programs in a child process under OS limits: what ends a program the sandbox's checks cannot.

The sandbox's checks (`ramp_lite.sandbox`) run inside the program's own interpreter:
they cannot stop one C call that runs for minutes (`sorted` of a million huge lists)
or a crash of the interpreter (iterators nested 150,000 deep overflow the C stack).
So every program runs in a child process:

    this process (env, perceptor)  <-- API calls and answers over a socket -->  child: the program
          |  control socket                                                      ^ fork
          +------------------------------------------------------------> server process

- The server is a small interpreter started once (`python -I -S`: no site, no user
  paths, only ramp_lite, gcmp.errors and numpy imported). For each program it forks a
  child, so a program starts in milliseconds in a process that holds nothing of this
  one: no environment, perceptor, model weights or open files.
- The child caps itself before the program runs: CPU time (RLIMIT_CPU, the wall limit
  rounded up), address space (RLIMIT_AS: its size plus `max_memory_mb`), no new
  processes (RLIMIT_NPROC; a child of root first becomes user nobody, since root
  ignores that limit), no file writes (RLIMIT_FSIZE) and no new file descriptors at
  all (RLIMIT_NOFILE at its four open ones: no files, sockets or network), no core
  dumps. Then it checks and runs the program (`run_in_process`),
  sending each API call to this process and waiting for the answer.
- The server is the watchdog: it kills the child with SIGKILL when the wall-clock limit
  (`max_seconds`, API calls included, plus a short grace) passes or when this process
  asks (a message it refuses, too many API calls), and reports how the child ended.

A segfault, a kill or a limit is a `ProgramCrashed` or `SandboxLimit` with its reason;
this process and the suite go on. Values the child sends are unpickled with only
`Box` and `Point` allowed as classes.
"""

from __future__ import annotations

import atexit
import io
import math
import os
import pickle
import select
import signal
import socket
import struct
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Mapping

from gcmp.errors import GcmpError
from ramp_lite.api import Box, Point
from ramp_lite.sandbox import (ExecutionResult, ProgramCrashed, ProgramFailed, SandboxError, SandboxLimit,
                               SandboxLimits, SandboxViolation, run_in_process)

GRACE_SECONDS = 0.5  # the child's own time check (which names the line) goes first
STARTUP_SECONDS = 60.0  # an interpreter start and numpy's import on a busy machine
MAX_MESSAGE_BYTES = 16 * 2**20  # largest message the child may send (arguments of one API call)
_HEADER = struct.Struct("!I")
_ERRORS: dict[str, type[SandboxError]] = {
    "violation": SandboxViolation, "limit": SandboxLimit, "failed": ProgramFailed,
}
_CHANNEL_FD = 3  # the child's socket to this process; the only descriptor besides 0-2
NOBODY = 65534  # the uid/gid a child started as root runs as


# ----------------------------------------------------------------------------- framing

def _frame(obj: Any) -> bytes:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    return _HEADER.pack(len(data)) + data


def _send(sock: socket.socket, obj: Any, fds: tuple[int, ...] = ()) -> None:
    frame = _frame(obj)
    if fds:
        sent = socket.send_fds(sock, [frame], list(fds))
        frame = frame[sent:]
    sock.sendall(frame)


def _read_exact(sock: socket.socket, n: int) -> bytes:
    chunks, got = [], 0
    while got < n:
        chunk = sock.recv(min(n - got, 1 << 20))
        if not chunk:
            raise EOFError
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def _recv(sock: socket.socket, loads: Callable[[bytes], Any] = pickle.loads,
          max_bytes: int = MAX_MESSAGE_BYTES) -> Any:
    (size,) = _HEADER.unpack(_read_exact(sock, _HEADER.size))
    if size > max_bytes:
        raise ValueError(f"a message of {size} bytes (limit {max_bytes})")
    return loads(_read_exact(sock, size))


class _ProgramValues(pickle.Unpickler):
    """Unpickles what a child sends: plain values, `Box` and `Point`; no other class."""

    _CLASSES = {("ramp_lite.api", "Box"): Box, ("ramp_lite.api", "Point"): Point}

    def find_class(self, module: str, name: str) -> Any:
        try:
            return self._CLASSES[(module, name)]
        except KeyError:
            raise pickle.UnpicklingError(f"{module}.{name} cannot be passed to the robot API") from None


def _program_values(data: bytes) -> Any:
    try:
        return _ProgramValues(io.BytesIO(data)).load()
    except Exception as exc:  # a damaged pickle can raise nearly anything
        raise pickle.UnpicklingError(f"{type(exc).__name__}: {exc}") from None


# ----------------------------------------------------------------------------- this process

class ProgramServer:
    """Runs programs in children of one server process; starts it on first use (and again after
    it died). One program at a time; safe to share between threads."""

    def __init__(self) -> None:
        self._proc = None
        self._control: socket.socket | None = None
        self._owner = os.getpid()
        self._lock = threading.Lock()
        self._unreported = False  # the last child answered; the server's report of its exit is still unread

    def run(self, source: str, functions: Mapping[str, Callable[..., Any]], limits: SandboxLimits) -> ExecutionResult:
        """Run `source` in a child with `functions` served here; see the module docstring."""
        with self._lock:
            mine, theirs = socket.socketpair()
            kill_r, kill_w = os.pipe()  # per program, so that a late request never reaches the next one
            try:
                control = self._server()
                _send(control, (source, tuple(functions), limits), fds=(theirs.fileno(), kill_r))
                if self._unreported:
                    self._unreported = False
                    _recv(control)  # the server sends it before it reads our request
                theirs.close()
                os.close(kill_r)
                kill_r = -1
                return self._serve(control, mine, kill_w, functions, limits)
            except SandboxError:
                raise
            except (EOFError, OSError) as exc:
                self.close()
                raise ProgramCrashed(f"the sandbox server process failed ({type(exc).__name__}: {exc})") from None
            except BaseException:
                self.close()  # interrupted mid-program (Ctrl-C): its reports must not reach the next program
                raise
            finally:
                theirs.close()
                mine.close()
                for fd in (kill_r, kill_w):
                    if fd >= 0:
                        os.close(fd)

    def _serve(self, control: socket.socket, channel: socket.socket, kill: int,
               functions: Mapping[str, Callable[..., Any]], limits: SandboxLimits) -> ExecutionResult:
        # backstop for a server that fails to stop its child: it reports within the limit plus grace
        control.settimeout(limits.max_seconds + GRACE_SECONDS + 10.0)
        channel.settimeout(limits.max_seconds + GRACE_SECONDS + 10.0)
        answer, refused = self._answer_calls(channel, kill, functions, limits)
        if answer is not None and refused is None:
            # the child only exits now: the server's report of it is read before the next program
            self._unreported = True
            return _outcome(answer, 0, None, limits)
        _, status, killed = _recv(control)
        return _outcome(answer, status, refused if killed == "refused" else killed, limits)

    @staticmethod
    def _answer_calls(channel: socket.socket, kill: int, functions: Mapping[str, Callable[..., Any]],
                      limits: SandboxLimits) -> tuple[Any, str | None]:
        """Serve the child's API calls until its answer or until its socket closes (it died):
        (its answer or None, why it was refused or None)."""
        calls = 0
        while True:
            try:
                message = _recv(channel, _program_values)
            except EOFError:
                return None, None
            except (ValueError, pickle.UnpicklingError) as exc:
                _request_kill(kill)
                return None, f"the program sent a message the executor refuses ({exc})"
            if not (isinstance(message, tuple) and message and message[0] in ("call", "done")):
                _request_kill(kill)
                return None, "the program sent a message the executor refuses"
            if message[0] == "done":
                return message, None
            calls += 1
            if calls > limits.max_api_calls:
                _request_kill(kill)
                return None, f"more than {limits.max_api_calls} API calls"
            reply = _call(functions, message)
            try:
                frame = _frame(reply)
            except Exception as exc:  # a value that cannot be pickled
                frame = _frame(("raise", "TypeError", f"{message[1]} returned a value the program cannot receive ({exc})"))
            try:
                channel.sendall(frame)
            except OSError:  # the child was killed while we answered
                pass

    @property
    def pid(self) -> int | None:
        """The server process's id (None before the first program and after `close`)."""
        return None if self._proc is None else self._proc.pid

    def _server(self) -> socket.socket:
        if self._owner != os.getpid():  # a forked copy of this object: never touch the parent's server
            self._proc, self._control, self._owner = None, None, os.getpid()
        if self._proc is not None and self._proc.poll() is None and self._control is not None:
            return self._control
        self.close()
        import subprocess

        import gcmp
        import ramp_lite

        paths = [str(Path(m.__file__).resolve().parents[1]) for m in (ramp_lite, gcmp)] + sys.path
        ours, theirs = socket.socketpair()
        boot = (f"import sys; sys.path[:0] = {paths!r}; "
                f"from ramp_lite.isolation import serve; serve({theirs.fileno()})")
        # No secrets (API keys) in the server's environment; one BLAS thread, since a fork keeps only
        # the calling thread; a fixed hash seed, so that set order is the same in every run.
        env = {k: v for k, v in os.environ.items() if k in ("PATH", "LD_LIBRARY_PATH", "LANG", "LC_ALL")}
        env.update(PYTHONHASHSEED="0", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
        try:
            self._proc = subprocess.Popen([sys.executable, "-I", "-S", "-c", boot], pass_fds=(theirs.fileno(),),
                                          stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                          stderr=subprocess.PIPE, env=env, start_new_session=True)
        except OSError as exc:
            ours.close()
            raise GcmpError(f"cannot start the sandbox server process ({exc})") from None
        finally:
            theirs.close()
        ours.settimeout(STARTUP_SECONDS)
        try:
            ready = _recv(ours) == "ready"
        except (EOFError, OSError):
            ready = False
        if not ready:
            ours.close()
            self._proc.kill()
            _, err = self._proc.communicate()
            last = (err.decode(errors="replace").strip().splitlines() or ["no output"])[-1]
            self._proc = None
            raise GcmpError(f"the sandbox server process did not start: {last}")
        self._proc.stderr.close()
        self._control = ours
        return ours

    def close(self) -> None:
        """Stop the server process (it also stops when this process ends)."""
        if self._owner != os.getpid():
            return
        if self._control is not None:
            self._control.close()
            self._control = None
        self._unreported = False
        if self._proc is not None:
            try:
                self._proc.wait(timeout=5)
            except Exception:
                self._proc.kill()
                self._proc.wait()
            self._proc = None


def _request_kill(kill: int) -> None:
    try:
        os.write(kill, b"k")
    except OSError:  # the server already reaped the child and closed its end
        pass


def _call(functions: Mapping[str, Callable[..., Any]], message: tuple) -> tuple:
    """Run one API call for the child: ("value", result) or ("raise", exception class name, message)."""
    try:
        _, name, args, kwargs = message
        fn = functions[name]
    except (ValueError, KeyError, TypeError):
        return ("raise", "TypeError", "not an API call")
    try:
        return ("value", fn(*args, **kwargs))
    except Exception as exc:
        return ("raise", type(exc).__name__, str(exc))


def _outcome(answer: Any, status: int, killed: str | None, limits: SandboxLimits) -> ExecutionResult:
    """The program's result, or the `SandboxError` of how it ended."""
    if killed == "time":
        raise SandboxLimit(f"time limit of {limits.max_seconds:g} s exceeded (the program's process was killed)")
    if killed:
        raise SandboxLimit(killed)
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        if sig == signal.SIGXCPU:
            raise SandboxLimit(f"CPU time limit of {math.ceil(limits.max_seconds):d} s exceeded")
        raise ProgramCrashed(f"the program's process died of {signal.Signals(sig).name}"
                             + (" (a crash inside the interpreter)" if sig in (signal.SIGSEGV, signal.SIGBUS) else ""))
    if answer is None:
        raise ProgramCrashed(f"the program's process exited with code {os.WEXITSTATUS(status)} without an answer")
    try:
        _, kind, *rest = answer
        if kind == "ok":
            api_calls, lines, seconds, output = rest
            return ExecutionResult(int(api_calls), int(lines), float(seconds), str(output))
        reason, line = rest
    except (TypeError, ValueError):
        raise ProgramCrashed("the program's process sent a malformed answer") from None
    raise _ERRORS.get(kind, ProgramCrashed)(str(reason), line if isinstance(line, int) else None)


SERVER = ProgramServer()
"""The server `run_program` uses (one per process)."""


def run_isolated(source: str, functions: Mapping[str, Callable[..., Any]], limits: SandboxLimits) -> ExecutionResult:
    """Run `source` in a child process of the shared server (see `ramp_lite.sandbox.run_program`)."""
    return SERVER.run(source, functions, limits)


atexit.register(SERVER.close)


# ----------------------------------------------------------------------------- the server process

def serve(control_fd: int) -> None:
    """The server process's loop: for each program sent on `control_fd`, fork a child, watch it,
    report how it ended. Returns when this process's parent closes the control socket."""
    import numpy  # children unpickle the API's arrays (get_image) and numpy scalars, and cannot import

    pickle.loads(pickle.dumps((numpy.zeros((1, 1, 3), numpy.uint8), numpy.float32(1)), protocol=pickle.HIGHEST_PROTOCOL))
    control = socket.socket(fileno=control_fd)
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)
    _send(control, "ready")
    while True:
        try:
            data, fds, _, _ = socket.recv_fds(control, _HEADER.size, 2)
            if not data:
                return
            (size,) = _HEADER.unpack(data + _read_exact(control, _HEADER.size - len(data)))
            source, names, limits = pickle.loads(_read_exact(control, size))
        except (OSError, EOFError):
            return
        channel, kill = fds
        pid = os.fork()
        if pid == 0:
            try:
                control.detach()
                _child(channel, source, names, limits)
            finally:
                os._exit(70)
        os.close(channel)
        status, killed = _watch(pid, control, kill, wake_r, limits.max_seconds + GRACE_SECONDS)
        os.close(kill)
        if killed == "parent gone":
            return
        try:
            _send(control, ("exit", status, killed))
        except OSError:
            return


def _watch(pid: int, control: socket.socket, kill: int, wake: int, seconds: float) -> tuple[int, str | None]:
    """Wait for child `pid`; SIGKILL it when `seconds` pass, when the parent writes to `kill` or
    closes the control socket. (wait status, why it was killed: None, "time", "refused", "parent gone")."""
    deadline = time.monotonic() + seconds
    killed = None
    watch_control = True
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return status, killed
        remaining = deadline - time.monotonic()
        if killed is None and remaining <= 0:
            os.kill(pid, signal.SIGKILL)
            killed = "time"
            continue
        watched = [wake] if killed else [wake, kill] + [control] * watch_control
        ready, _, _ = select.select(watched, [], [], None if killed else remaining)
        if wake in ready:
            os.read(wake, 4096)
        if killed is None and kill in ready:
            os.kill(pid, signal.SIGKILL)
            killed = "refused"
        elif killed is None and control in ready:
            try:
                queued = control.recv(1, socket.MSG_PEEK)
            except OSError:
                queued = b""
            if queued:  # the next program: the child answered and is exiting
                watch_control = False
            else:
                os.kill(pid, signal.SIGKILL)
                killed = "parent gone"


def _child(channel_fd: int, source: str, names: tuple[str, ...], limits: SandboxLimits) -> None:
    """In the forked child: restrict this process, run the program, send the answer, exit."""
    signal.set_wakeup_fd(-1)
    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
    os.dup2(channel_fd, _CHANNEL_FD)  # then close everything else: the server's sockets and pipes
    os.closerange(_CHANNEL_FD + 1, 1 << 16)
    channel = socket.socket(fileno=_CHANNEL_FD)
    restrict_process(limits)
    try:
        result = run_in_process(source, {name: _proxy(channel, name) for name in names}, limits)
        answer: tuple = ("done", "ok", result.api_calls, result.lines, result.seconds, result.output)
    except SandboxError as exc:
        kind = next((k for k, cls in _ERRORS.items() if isinstance(exc, cls)), "crashed")
        answer = ("done", kind, exc.reason, exc.line)
    _send(channel, answer)
    os._exit(0)


def restrict_process(limits: SandboxLimits) -> None:
    """Cap this process (a program's child): CPU seconds, address space, no new processes, files
    or descriptors, no core dumps; as root, also become user `NOBODY`. Call with descriptors 0 to 3
    open and no other (a free number below 4 would let one file be opened)."""
    import resource

    cpu = resource.getrusage(resource.RUSAGE_SELF)
    used = cpu.ru_utime + cpu.ru_stime
    soft = int(math.ceil(used + limits.max_seconds))
    resource.setrlimit(resource.RLIMIT_CPU, (soft, soft + 1))
    with open("/proc/self/statm", "rb") as f:
        size = int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")
    cap = size + int(limits.max_memory_mb * 2**20)
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    for limit in (resource.RLIMIT_CORE, resource.RLIMIT_FSIZE, resource.RLIMIT_NPROC):
        resource.setrlimit(limit, (0, 0))
    resource.setrlimit(resource.RLIMIT_NOFILE, (_CHANNEL_FD + 1, _CHANNEL_FD + 1))
    if os.getuid() == 0:  # root ignores RLIMIT_NPROC: become nobody, who has no process to spare
        try:
            os.setgroups([])
            os.setgid(NOBODY)
            os.setuid(NOBODY)
        except PermissionError:  # a container that forbids it: the other limits still hold
            pass


def _proxy(channel: socket.socket, name: str) -> Callable[..., Any]:
    """The child's stand-in for API function `name`: send the call, wait for the answer."""

    def call(*args: Any, **kwargs: Any) -> Any:
        try:
            _send(channel, ("call", name, args, kwargs))
        except (pickle.PicklingError, TypeError, AttributeError) as exc:
            raise TypeError(f"{name}: arguments must be numbers, strings, lists, dicts, Box or Point ({exc})") from None
        kind, *rest = _recv(channel)
        if kind == "value":
            return rest[0]
        raise _exception(*rest)

    call.__name__ = name
    return call


_REMOTE: dict[str, type[Exception]] = {}


def _exception(name: str, message: str) -> Exception:
    """An exception of the class `name` an API call raised in the parent: the builtin of that name,
    else a `GcmpError` subclass named so (the reason reports `program raised NoTarget`)."""
    import builtins

    from gcmp.errors import GcmpError

    cls = getattr(builtins, name, None)
    if not (isinstance(cls, type) and issubclass(cls, Exception)):
        cls = _REMOTE.setdefault(name, type(name, (GcmpError,), {}))
    return cls(message)
