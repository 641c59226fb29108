"""Code generators of the planner: offline template filling, an OpenAI-compatible chat
client, and a local transformers causal LM.

Every generator has `generate(prompt) -> code`. The chat-capable ones also have
`chat(messages) -> str`, which the LLM rewriter uses. `make_generator("template" |
"openai" | "hf:PATH")` builds one by name.
"""

from __future__ import annotations

import json
import os
import re
import time
from pathlib import Path
from typing import Protocol

from gcmp.errors import GcmpError
from ramp_lite.codebase import NoFit
from ramp_lite.grammar import SlotGrammar, default_grammar
from ramp_lite.prompt import Prompt
from ramp_lite.rewriter import Rewriter, load_rule_rewriter

_FENCE_RE = re.compile(r"```(?:python|py)?[ \t]*\n(.*?)(?:```|$)", re.DOTALL)
_DEFINITION_RE = re.compile(r"^this is an? ([a-z]+) (.+)$", re.IGNORECASE)
_SENTENCE_RE = re.compile(r"(?<=[.!?])\s+")


class GenerationError(GcmpError):
    """The generator could not produce a program (no template fits, the endpoint failed, ...)."""


class Generator(Protocol):
    def generate(self, prompt: Prompt) -> str:
        """Python source of a program for `prompt.instruction`."""


def extract_code(answer: str) -> str:
    """The program in a model's answer: the first fenced block, else the whole answer."""
    found = _FENCE_RE.search(answer)
    return (found.group(1) if found else answer).strip() + "\n"


class TemplateGenerator:
    """Offline: fill the slots of the most relevant demonstration that fits the instruction.

    Demonstrations are tried from the last (most relevant) to the first. The instruction and
    the templates are both put in canonical form by the rule rewriter, and slot values are
    read with the noun-phrase grammar (`ramp_lite.grammar`): a demonstration whose slots the
    instruction cannot fill faithfully is skipped, and when none fits, `GenerationError` gives
    each demonstration's reason. It never writes a program that a failed attempt of the prompt
    already ran: re-planning moves on to the next demonstration. When the instruction defines
    made-up words by example ("This is a dax heart."), the demonstrations are first tried with
    the definitions put in ("a dax" becomes "the heart"), then with the instruction as it is.
    """

    def __init__(self, rewriter: Rewriter | None = None, grammar: SlotGrammar | None = None):
        self.rewriter = rewriter or load_rule_rewriter()
        self._grammar = grammar

    @property
    def grammar(self) -> SlotGrammar:
        """The slot grammar (built on first use: the expression templates and the asset catalogue)."""
        if self._grammar is None:
            self._grammar = default_grammar()
        return self._grammar

    def generate(self, prompt: Prompt) -> str:
        tried = {a.code for a in prompt.attempts}
        reasons = []
        texts = []
        for instruction in (resolve_definitions(prompt.instruction), prompt.instruction):
            if instruction is None:
                continue
            texts.append(self.rewriter.rewrite(instruction))
            for program in reversed(prompt.demonstrations):
                try:
                    code = program.instantiate(program.fill(instruction, self.grammar, self.rewriter.rewrite))
                except NoFit as exc:
                    reasons.append(str(exc))
                    continue
                if code in tried:
                    reasons.append(f"{program.id}: already tried")
                    continue
                return code
        raise GenerationError(f"template generator: no demonstration fits '{texts[0]}' "
                              f"({'; '.join(dict.fromkeys(reasons)) or 'no demonstrations'})")


def resolve_definitions(instruction: str) -> str | None:
    """The instruction with its "This is a <word> <thing>." sentences put in: the sentences go and
    every later "a <word>" / "the <word>" / "<word>" reads "the <thing>" / "<thing>"; None when it
    defines no word."""
    sentences = _SENTENCE_RE.split(instruction.strip())
    words: dict[str, str] = {}
    rest = []
    for sentence in sentences:
        found = _DEFINITION_RE.match(sentence.rstrip(".!? "))
        if found:
            words[found[1].lower()] = found[2].strip()
        else:
            rest.append(sentence)
    if not words or not rest:
        return None
    text = " ".join(rest)
    for word, thing in words.items():
        text = re.sub(rf"\b(?:an?|the) {re.escape(word)}\b", f"the {thing}", text, flags=re.IGNORECASE)
        text = re.sub(rf"\b{re.escape(word)}\b", thing, text, flags=re.IGNORECASE)
    return text


class OpenAIGenerator:
    """A chat-completions client for any OpenAI-compatible endpoint (standard library only)."""

    def __init__(self, base_url: str, model: str, api_key: str | None = None, timeout: float = 60.0,
                 retries: int = 3, backoff: float = 1.0, temperature: float = 0.0, max_tokens: int = 1024,
                 send_image: bool = True):
        self.url = base_url.rstrip("/") + "/chat/completions"
        self.model, self.api_key = model, api_key
        self.timeout, self.retries, self.backoff = timeout, retries, backoff
        self.temperature, self.max_tokens, self.send_image = temperature, max_tokens, send_image

    @classmethod
    def from_env(cls, **kwargs) -> "OpenAIGenerator":
        """Endpoint from RAMP_OPENAI_BASE_URL / _MODEL / _API_KEY (or OPENAI_BASE_URL, OPENAI_MODEL,
        OPENAI_API_KEY); the base URL defaults to https://api.openai.com/v1."""
        env = os.environ
        base = env.get("RAMP_OPENAI_BASE_URL") or env.get("OPENAI_BASE_URL") or "https://api.openai.com/v1"
        model = env.get("RAMP_OPENAI_MODEL") or env.get("OPENAI_MODEL")
        if not model:
            raise GenerationError("openai generator: set RAMP_OPENAI_MODEL (or OPENAI_MODEL) to the model name")
        key = env.get("RAMP_OPENAI_API_KEY") or env.get("OPENAI_API_KEY")
        return cls(base, model, key, **kwargs)

    def generate(self, prompt: Prompt) -> str:
        return extract_code(self.chat(prompt.messages(with_image=self.send_image)))

    def chat(self, messages: list[dict]) -> str:
        """The assistant's answer to `messages`; retries on timeouts, 429 and 5xx."""
        import http.client  # here: the offline commands do not need the HTTP stack
        import urllib.error
        import urllib.request

        body = json.dumps({"model": self.model, "messages": messages, "temperature": self.temperature,
                           "max_tokens": self.max_tokens}).encode()
        headers = {"Content-Type": "application/json"}
        if self.api_key:
            headers["Authorization"] = f"Bearer {self.api_key}"
        last = "no attempt"
        for attempt in range(self.retries + 1):
            if attempt:
                time.sleep(self.backoff * 2 ** (attempt - 1))
            request = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
            try:
                with urllib.request.urlopen(request, timeout=self.timeout) as response:
                    return _answer(json.loads(response.read().decode()), self.url)
            except urllib.error.HTTPError as exc:
                detail = exc.read().decode(errors="replace")[:300]
                last = f"HTTP {exc.code}: {detail}"
                if exc.code != 429 and exc.code < 500:
                    break
            except (urllib.error.URLError, TimeoutError, http.client.HTTPException, ConnectionError) as exc:
                last = f"{type(exc).__name__}: {getattr(exc, 'reason', exc)}"
            except json.JSONDecodeError:
                last = "the answer is not JSON"
        raise GenerationError(f"openai generator: {self.url} failed after {attempt + 1} attempt(s) ({last})")


def _answer(payload: dict, url: str) -> str:
    try:
        content = payload["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise GenerationError(f"openai generator: {url} answered without choices[0].message.content") from None
    if isinstance(content, list):  # some servers answer with content parts
        content = "".join(part.get("text", "") for part in content if isinstance(part, dict))
    return str(content or "")


class HFGenerator:
    """A local transformers causal LM (a folder saved with `save_pretrained`), greedy decoding."""

    def __init__(self, path: str | Path, max_new_tokens: int = 256, device: str = "cpu"):
        from transformers import AutoModelForCausalLM, AutoTokenizer

        path = Path(path)
        if not path.is_dir():
            raise GenerationError(f"hf generator: model folder not found: {path}")
        self.tokenizer = AutoTokenizer.from_pretrained(str(path))
        self.model = AutoModelForCausalLM.from_pretrained(str(path)).to(device).eval()
        self.max_new_tokens, self.device = max_new_tokens, device

    def generate(self, prompt: Prompt) -> str:
        return extract_code(self.complete(prompt.text()))

    def chat(self, messages: list[dict]) -> str:
        if getattr(self.tokenizer, "chat_template", None):
            text = self.tokenizer.apply_chat_template(messages, tokenize=False, add_generation_prompt=True)
        else:
            text = "\n\n".join(m["content"] if isinstance(m["content"], str) else
                               " ".join(p.get("text", "") for p in m["content"]) for m in messages)
        return self.complete(text)

    def complete(self, text: str) -> str:
        """The model's continuation of `text` (new tokens only)."""
        import torch

        inputs = self.tokenizer(text, return_tensors="pt").to(self.device)
        pad = self.tokenizer.pad_token_id if self.tokenizer.pad_token_id is not None else self.tokenizer.eos_token_id
        with torch.no_grad():
            out = self.model.generate(**inputs, max_new_tokens=self.max_new_tokens, do_sample=False,
                                      pad_token_id=pad)
        return self.tokenizer.decode(out[0, inputs["input_ids"].shape[1]:], skip_special_tokens=True)


def make_generator(spec: str) -> Generator:
    """`template`, `openai` (endpoint from the environment) or `hf:PATH`."""
    if spec == "template":
        return TemplateGenerator()
    if spec == "openai":
        return OpenAIGenerator.from_env()
    if spec.startswith("hf:"):
        return HFGenerator(spec[3:])
    raise GenerationError(f"unknown generator '{spec}' (choose template, openai or hf:PATH)")
