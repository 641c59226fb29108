"""The planner prompt: API documentation, demonstrations (most relevant last), the task.

Layout of `Prompt.text()` (paper §3.2.3 and appendix D):

    <system line>
    <API_DOC>
    # Examples
    # Instruction: <demonstration 1 instruction>
    <demonstration 1 code>
    ...                                   (most relevant demonstration last)
    [# Failed attempts
    # Attempt 1 failed: <what went wrong>
    # <the failed program, commented out>]  (after re-planning only)
    # Task
    # Instruction: <the instruction>
    <nothing: the model continues with code>

`Prompt.messages()` gives the same as OpenAI-style chat messages, with the scene image
as a base64 PNG part for multimodal models, followed by the instruction's own pictures
(VIMA-Bench's image placeholders: objects, goal scenes, frames), each after its slot name;
the instruction itself carries their text forms for text-only models.
"""

from __future__ import annotations

import base64
import io
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ramp_lite.api import API_DOC
from ramp_lite.codebase import Program

SYSTEM = ("You control a robot arm by writing short Python programs that use only the robot API below. "
          "No imports. Answer with the program only.")


@dataclass(frozen=True)
class Attempt:
    """A program that was run for the instruction and what went wrong (the error or the API's report)."""

    code: str
    error: str


@dataclass
class Prompt:
    """Everything a generator needs for one instruction."""

    instruction: str
    demonstrations: list[Program]  # most relevant last
    rewritten: str | None = None
    image: Any = None  # H x W x 3 uint8 array of the scene, for multimodal generators
    images: dict[str, Any] = field(default_factory=dict)  # the instruction's pictures, by slot name
    api_doc: str = field(default=API_DOC)
    attempts: list[Attempt] = field(default_factory=list)  # failed attempts, oldest first

    def examples_text(self) -> str:
        """The demonstrations as instruction comments followed by code."""
        blocks = [f"# Instruction: {p.instruction}\n{p.example_code.rstrip()}" for p in self.demonstrations]
        return "\n\n".join(blocks)

    def task_text(self) -> str:
        """The failed attempts (if any), then the task's instruction."""
        failed = ""
        if self.attempts:
            blocks = []
            for n, attempt in enumerate(self.attempts, 1):
                code = "\n".join(f"# {line}" for line in attempt.code.rstrip().splitlines())
                blocks.append(f"# Attempt {n} failed: {' '.join(attempt.error.split())}\n{code}")
            failed = "# Failed attempts (write a different program)\n" + "\n".join(blocks) + "\n\n"
        return f"{failed}# Task\n# Instruction: {self.instruction}\n"

    def text(self) -> str:
        """The whole prompt as one string (for completion models)."""
        return f"{SYSTEM}\n\n{self.api_doc}\n# Examples\n{self.examples_text()}\n\n{self.task_text()}"

    def messages(self, with_image: bool = True) -> list[dict]:
        """Chat messages: system + API docs, then the examples, task and (optionally) the image."""
        user_text = f"# Examples\n{self.examples_text()}\n\n{self.task_text()}"
        content: Any = user_text
        if with_image and (self.image is not None or self.images):
            content = [{"type": "text", "text": user_text}]
            if self.image is not None:
                content.append({"type": "image_url", "image_url": {"url": image_data_url(self.image)}})
            for name, picture in self.images.items():
                content += [{"type": "text", "text": f"Picture {{{name}}} of the instruction:"},
                            {"type": "image_url", "image_url": {"url": image_data_url(picture)}}]
        return [{"role": "system", "content": f"{SYSTEM}\n\n{self.api_doc}"}, {"role": "user", "content": content}]


def image_data_url(image: Any) -> str:
    """An `H x W x 3` uint8 array (or PNG bytes) as a `data:image/png;base64,...` URL."""
    if isinstance(image, (bytes, bytearray)):
        png = bytes(image)
    else:
        from PIL import Image

        buffer = io.BytesIO()
        Image.fromarray(np.asarray(image, dtype=np.uint8)).save(buffer, format="PNG")
        png = buffer.getvalue()
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")
