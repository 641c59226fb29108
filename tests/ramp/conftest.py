"""Fixtures of the ramp_lite planner and sandbox tests."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import yaml

os.environ.setdefault("HF_HUB_OFFLINE", "1")

from ramp_lite.api import Box, Point  # noqa: E402

QUERIES = Path(__file__).with_name("queries.yaml")


class RecordingAPI:
    """A robot API that answers every query with fixed boxes and remembers every call."""

    def __init__(self):
        self.calls: list[tuple] = []

    def detect(self, query):
        self.calls.append(("detect", query))
        return [Box(10, 10, 30, 30)]

    def locate(self, query):
        self.calls.append(("locate", query))
        return Point(20, 20)

    def detect_same(self, attribute, reference_query):
        self.calls.append(("detect_same", attribute, reference_query))
        return [Box(40, 40, 60, 60), Box(70, 70, 90, 90)]

    def pick_place(self, pick, place, yaw=None):
        self.calls.append(("pick_place", pick, place, yaw))
        return True

    def rotate(self, obj, degrees):
        self.calls.append(("rotate", obj, degrees))
        return True

    def push(self, start, end):
        self.calls.append(("push", start, end))
        return True

    def sweep(self, obj, place, avoid=None):
        self.calls.append(("sweep", obj, place, avoid))
        return True

    def free_spot(self):
        self.calls.append(("free_spot",))
        return Point(200, 200)

    def get_image(self):
        self.calls.append(("get_image",))
        return np.zeros((8, 8, 3), np.uint8)


@pytest.fixture(autouse=True)
def one_torch_thread():
    """The planner's sentence encoder is tiny: one thread, as the ramp-lite commands use
    (threads competing for shared cores make it many times slower)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def api() -> RecordingAPI:
    return RecordingAPI()


@pytest.fixture(scope="session")
def encoder():
    """The offline MiniLM, loaded once for the whole session."""
    from ramp_lite.retriever import load_encoder

    return load_encoder()


@pytest.fixture(scope="session")
def codebase():
    from ramp_lite.codebase import load_codebase

    return load_codebase()


@pytest.fixture(scope="session")
def queries() -> dict:
    """task -> {"plain": [...], "paraphrased": [...]} test instructions."""
    return yaml.safe_load(QUERIES.read_text())


@pytest.fixture(scope="session")
def suite_for_retrieval():
    """The task suite (only its instructions are used: no environment)."""
    from ramp_lite.tasks import load_suite

    return load_suite()
