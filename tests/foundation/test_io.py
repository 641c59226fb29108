import os

import pytest

from gcmp.errors import GcmpError, run_cli
from gcmp.io import atomic_path, atomic_write_json


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("killed")
    assert target.read_bytes() == b"old"
    assert sorted(os.listdir(tmp_path)) == ["out.bin"]


def test_atomic_json_permissions(tmp_path):
    atomic_write_json(tmp_path / "a" / "b.json", {"x": 1})
    path = tmp_path / "a" / "b.json"
    assert path.read_text() == '{"x": 1}\n'
    assert path.stat().st_mode & 0o044  # readable by others, not mkstemp's 0600


def test_atomic_json_rejects_nan(tmp_path):
    with pytest.raises(ValueError):
        atomic_write_json(tmp_path / "n.json", {"x": float("nan")})
    assert not (tmp_path / "n.json").exists()


def test_run_cli_maps_user_errors(capsys):
    def main(argv):
        raise GcmpError("dataset folder not found: /nowhere")

    assert run_cli(main, []) == 2
    err = capsys.readouterr().err
    assert err.strip() == "error: dataset folder not found: /nowhere"
