"""Stopping `gcmp quickstart` (SIGTERM, as `kill` sends) stops the command it is running and that
command's processes too, keeps nothing half-done as finished, and says so."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def _processes_naming(text: str) -> dict[int, str]:
    """Live processes whose command line holds `text` (from /proc), pid -> command line."""
    found = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if text in cmdline and state != "Z":
            found[int(entry.name)] = cmdline
    return found


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table from /proc")
def test_sigterm_stops_the_running_stage_command_and_its_processes(tmp_path):
    out = tmp_path / "qs"
    parent = subprocess.Popen([sys.executable, "-m", "gcmp.quickstart", "quickstart", "--smoke", "--out", str(out)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline, children = time.monotonic() + 300, {}
        while not children and time.monotonic() < deadline and parent.poll() is None:
            children = {p: c for p, c in _processes_naming(str(out)).items() if p != parent.pid}
            time.sleep(0.05)
        assert children, "the quick start started no stage command"
        assert any("gcmp.data_gen.cli" in c for c in children.values()), children
        parent.send_signal(signal.SIGTERM)
        stdout, stderr = parent.communicate(timeout=120)
    finally:
        if parent.poll() is None:
            parent.kill()
    assert parent.returncode == 130 and "interrupted" in stderr, (parent.returncode, stderr[-2000:])
    assert "stopped gcmp-data; the stage resumes on the next run" in stdout
    for pid in children:
        assert not os.path.exists(f"/proc/{pid}") or pid not in _processes_naming(str(out)), children[pid]
    assert _processes_naming(str(out)) == {}
    assert not (out / ".stages" / "data.json").exists()
    assert "# stopped after" in (out / "logs" / "data.log").read_text()
