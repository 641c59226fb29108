"""Stopping `gcmp quickstart` (SIGTERM, as `kill` sends) stops the command it is running and that
command's processes too, keeps nothing half-done as finished, and says so."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table from /proc")


def _processes_naming(text: str) -> dict[int, str]:
    """Live (not zombie) processes whose command line holds `text` (from /proc), pid -> command line."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if text in cmdline and state != "Z":
            found[int(entry.name)] = cmdline
    return found


def _gone(text: str, seconds: float = 10.0) -> bool:
    deadline = time.monotonic() + seconds
    while _processes_naming(text) and time.monotonic() < deadline:
        time.sleep(0.05)
    return not _processes_naming(text)


# A command that stops on SIGINT whatever the disposition this test was started with (a
# background job of a script starts with SIGINT ignored, and a Python child inherits that)
STOPS_ON_SIGINT = "import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_stop_group_stops_a_command_and_the_workers_that_ignore_it(tmp_path):
    """A command whose worker ignores SIGINT and SIGTERM and outlives it: `stop_group` gives the
    group `grace` seconds, then kills what is left; a command that stops on SIGINT is not waited for."""
    from gcmp.quickstart import stop_group

    mark, ready = f"worker-of-{tmp_path.name}", tmp_path / "ready"
    worker = ("import signal, sys, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
              "signal.signal(signal.SIGTERM, signal.SIG_IGN); open(sys.argv[2], 'w').close(); time.sleep(120)")
    leader = (STOPS_ON_SIGINT + f"import subprocess, sys, time; subprocess.Popen([sys.executable, '-c', {worker!r}, {mark!r}, "
              f"{str(ready)!r}]); time.sleep(120)")
    proc = subprocess.Popen([sys.executable, "-c", leader], start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not ready.exists() and time.monotonic() < deadline:  # the worker ignores both signals now
            time.sleep(0.05)
        assert ready.exists() and _processes_naming(mark), "the worker did not start"
        start = time.monotonic()
        stop_group(proc, grace=1.0)
        took = time.monotonic() - start
        gone = _gone(mark, 5.0)  # before the clean-up below, which would kill it anyway
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode not in (None, -signal.SIGKILL)  # the leader stopped on SIGINT, not killed
    assert gone and 1.0 <= took < 30, took  # the worker outlived the grace, then was killed

    quick = subprocess.Popen([sys.executable, "-c", STOPS_ON_SIGINT + "import time; time.sleep(120)"],
                             start_new_session=True)
    time.sleep(0.5)
    start = time.monotonic()
    stop_group(quick, grace=30.0)
    assert quick.returncode is not None and time.monotonic() - start < 10


def test_sigterm_stops_the_running_stage_command_and_its_processes(tmp_path):
    """Started as a script's background job is (SIGINT ignored, which its commands would inherit)."""
    out = tmp_path / "qs"
    parent = subprocess.Popen([sys.executable, "-m", "gcmp.quickstart", "quickstart", "--smoke", "--out", str(out)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_ignore_sigint)
    children: dict[int, str] = {}
    try:
        deadline = time.monotonic() + 300
        while not children and time.monotonic() < deadline and parent.poll() is None:
            children = {p: c for p, c in _processes_naming(str(out)).items() if "gcmp.data_gen.cli" in c}
            time.sleep(0.05)
        assert children, "the quick start started no gcmp-data"
        parent.send_signal(signal.SIGTERM)
        signalled = time.monotonic()
        stdout, stderr = parent.communicate(timeout=120)
        took = time.monotonic() - signalled
    finally:
        if parent.poll() is None:
            parent.kill()
        for pid in children:  # on a failure, leave nothing running
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pid, signal.SIGKILL)
    assert parent.returncode == 130 and "interrupted" in stderr, (parent.returncode, stderr[-2000:])
    assert "stopped gcmp-data; the stage resumes on the next run" in stdout
    assert took < 8, took  # gcmp-data stopped on the SIGINT sent to its group, within stop_group's 10 s grace
    assert _gone(str(out)), _processes_naming(str(out))
    assert not (out / ".stages" / "data.json").exists()
    assert "# stopped after" in (out / "logs" / "data.log").read_text()
