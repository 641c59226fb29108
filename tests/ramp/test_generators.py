"""Prompt layout and the three generators (template, OpenAI-compatible, local HF model)."""

from __future__ import annotations

import base64
import json
import threading
from http.server import BaseHTTPRequestHandler, HTTPServer

import numpy as np
import pytest

from ramp_lite.api import API_DOC
from ramp_lite.generators import (GenerationError, HFGenerator, OpenAIGenerator, TemplateGenerator, extract_code,
                                  make_generator, resolve_definitions)
from ramp_lite.planner import Planner, PlannerConfig
from ramp_lite.prompt import Attempt, Prompt
from ramp_lite.sandbox import run_program


def _prompt(codebase, instruction, ids, image=None):
    return Prompt(instruction=instruction, demonstrations=[codebase.by_id(i) for i in ids], image=image)


def test_prompt_layout(codebase):
    prompt = _prompt(codebase, "put the cup into the bowl", ["rotate_by_degrees", "visual_manipulation_box"])
    text = prompt.text()
    assert API_DOC in text
    rotate_at = text.index("# Instruction: rotate the orange letter e by 120 degrees")
    manip_at = text.index("# Instruction: put the red block into the green bowl")
    assert rotate_at < manip_at < text.index("# Task\n# Instruction: put the cup into the bowl")  # most relevant last
    assert 'detect("the red block")[0]' in text and "${" not in text
    assert text.endswith("# Instruction: put the cup into the bowl\n")


def test_prompt_messages_with_image(codebase):
    image = np.zeros((4, 5, 3), np.uint8)
    messages = _prompt(codebase, "put the cup into the bowl", ["visual_manipulation_box"], image).messages()
    assert messages[0]["role"] == "system" and API_DOC in messages[0]["content"]
    text_part, image_part = messages[1]["content"]
    assert "put the cup into the bowl" in text_part["text"]
    url = image_part["image_url"]["url"]
    assert url.startswith("data:image/png;base64,")
    assert base64.b64decode(url.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert isinstance(_prompt(codebase, "x", [], image).messages(with_image=False)[1]["content"], str)


def test_prompt_messages_carry_the_instructions_pictures(codebase):
    pictures = {"scene": np.zeros((4, 4, 3), np.uint8), "frame1": np.ones((4, 4, 3), np.uint8)}
    prompt = Prompt(instruction="Rearrange to this {scene}.", demonstrations=[], images=pictures)
    parts = prompt.messages()[1]["content"]
    assert [p["type"] for p in parts] == ["text", "text", "image_url", "text", "image_url"]
    assert parts[1]["text"] == "Picture {scene} of the instruction:" and "{frame1}" in parts[3]["text"]
    assert isinstance(prompt.messages(with_image=False)[1]["content"], str)


def test_vima_wording_without_articles_fills_the_same_code(codebase):
    generator = TemplateGenerator()
    for instruction in ("First put red block into green bowl then put the object that was previously at its west "
                        "into the same green bowl.",
                        "first put the red block into the green bowl then put the object that was previously at "
                        "its west into the same green bowl"):
        code = generator.generate(_prompt(codebase, instruction, ["manipulate_old_neighbor"]))
        assert 'locate("the red block")' in code and 'locate("the green bowl")' in code and "the the" not in code
    for instruction in ("Put all objects with the same texture as checkered bowl into it.",
                        "Put all objects with the same texture as the checkered bowl into it."):
        code = generator.generate(_prompt(codebase, instruction, ["same_texture"]))  # VIMA's template: no article
        assert 'locate("the checkered bowl")' in code and "the the" not in code


def test_made_up_names_are_put_in_before_matching(codebase):
    instruction = ("This is a dax heart. This is a blicket pallet. small red cross is kobar than large red cross. "
                   "small green ring is kobar than big green ring. little gray block is kobar than large gray block. "
                   "Put the less kobar dax into the blicket.")
    assert resolve_definitions(instruction).endswith("Put the less kobar heart into the pallet.")
    assert resolve_definitions("Put the red block into the bowl.") is None
    code = TemplateGenerator().generate(_prompt(codebase, instruction, ["novel_noun", "novel_adj"]))
    assert 'locate("the " + size + " heart")' in code and 'locate("the pallet")' in code
    assert '"less" == "less"' in code


def test_template_generator_fills_the_most_relevant_fitting_demo(codebase, api):
    prompt = _prompt(codebase, "Could you please place the striped star in the wooden pan?",
                     ["rotate_by_degrees", "visual_manipulation_box"])
    code = TemplateGenerator().generate(prompt)
    assert 'detect("the striped star")' in code and 'detect("the wooden pan")' in code
    run_program(code, api)
    assert api.calls[-1][0] == "pick_place"


def test_template_generator_without_a_fitting_demo(codebase):
    with pytest.raises(GenerationError, match="no demonstration fits 'open the fridge'.*rotate_by_degrees"):
        TemplateGenerator().generate(_prompt(codebase, "Open the fridge", ["rotate_by_degrees"]))


def test_template_generator_refuses_with_each_demonstrations_reason(codebase):
    """A list where a demonstration takes one object is refused, never put into one query."""
    prompt = _prompt(codebase, "Put the red and green stripe cross and the magma triangle into the purple pallet.",
                     ["visual_manipulation_point", "visual_manipulation_box"])
    with pytest.raises(GenerationError, match=r"visual_manipulation_box: slot 'obj' .*'stripe' is not a word.*"
                                              r"visual_manipulation_point: slot 'obj'"):
        TemplateGenerator().generate(prompt)


def test_template_generator_moves_to_the_next_demonstration_after_a_failed_attempt(codebase, api):
    ids = ["visual_manipulation_point", "visual_manipulation_box"]
    first = TemplateGenerator().generate(_prompt(codebase, "put the red block into the green bowl", ids))
    assert 'detect("the red block")[0]' in first
    prompt = _prompt(codebase, "put the red block into the green bowl", ids)
    prompt.attempts = [Attempt(first, "line 1: IndexError: list index out of range")]
    second = TemplateGenerator().generate(prompt)
    assert second != first and 'locate("the red block")' in second
    prompt.attempts.append(Attempt(second, "line 3: NoTarget: pick_place: pick is None"))
    with pytest.raises(GenerationError, match="visual_manipulation_box: already tried"):
        TemplateGenerator().generate(prompt)
    text = prompt.text()  # an LLM sees the failed programs and their errors before the task
    assert text.index("# Attempt 2 failed: line 3: NoTarget") < text.index("# Task")
    assert '# obj = locate("the red block")' in text


def test_replanning_prompt_holds_one_more_demonstration_per_attempt(encoder, codebase):
    planner = Planner(PlannerConfig(), codebase=codebase, encoder=encoder)
    first = planner.plan("put the red block into the green bowl")
    again = planner.plan("put the red block into the green bowl", attempts=[Attempt(first.code, "it failed")],
                         retrieval=first.retrieval)
    assert len(again.prompt.demonstrations) == 3 and again.prompt.demonstrations[-1] == first.prompt.demonstrations[-1]
    assert again.code != first.code


def test_plan_end_to_end_for_every_query(encoder, codebase, queries, api):
    """Plain and paraphrased instructions of every task give a program that passes the sandbox."""
    planner = Planner(PlannerConfig(), codebase=codebase, encoder=encoder)
    for task, sets in queries.items():
        for instruction in sets["plain"][:1] + sets["paraphrased"][:1]:
            plan = planner.plan(instruction)
            run_program(plan.code, api)
            assert plan.prompt.demonstrations == plan.retrieval.demonstrations
    assert len(api.calls) > 20


def test_extract_code():
    assert extract_code("Sure:\n```python\nx = 1\n```\nDone.") == "x = 1\n"
    assert extract_code("x = 2") == "x = 2\n"
    assert extract_code("```\ny = 3") == "y = 3\n"


class _Server:
    """A local OpenAI-compatible endpoint that answers from a script of (status, body) replies."""

    def __init__(self, replies):
        self.replies, self.requests = list(replies), []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append((self.path, dict(self.headers), body))
                status, reply = outer.replies.pop(0) if outer.replies else (500, {"error": "no more replies"})
                data = json.dumps(reply).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args):
                pass

        self.httpd = HTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.httpd.shutdown()
        self.httpd.server_close()


def _answer(text):
    return 200, {"choices": [{"message": {"role": "assistant", "content": text}}]}


def test_openai_generator_against_a_local_server(codebase, monkeypatch):
    reply = _answer("```python\nobj = detect('the cup')[0]\npick_place(obj, detect('the bowl')[0])\n```")
    with _Server([(500, {"error": "busy"}), (429, {"error": "slow down"}), reply]) as server:
        monkeypatch.setenv("RAMP_OPENAI_BASE_URL", server.url)
        monkeypatch.setenv("RAMP_OPENAI_MODEL", "tiny-model")
        monkeypatch.setenv("RAMP_OPENAI_API_KEY", "sk-test")
        generator = OpenAIGenerator.from_env(backoff=0.01, timeout=5)
        image = np.full((4, 4, 3), 200, np.uint8)
        code = generator.generate(_prompt(codebase, "put the cup into the bowl", ["visual_manipulation_box"], image))
    assert code == "obj = detect('the cup')[0]\npick_place(obj, detect('the bowl')[0])\n"
    assert len(server.requests) == 3  # two retries
    path, headers, body = server.requests[-1]
    assert path == "/v1/chat/completions"
    assert headers["Authorization"] == "Bearer sk-test"
    assert body["model"] == "tiny-model" and body["messages"][0]["role"] == "system"
    assert body["messages"][1]["content"][1]["image_url"]["url"].startswith("data:image/png;base64,")


def test_openai_generator_gives_up_with_a_clear_error():
    with _Server([(400, {"error": "bad request"})]) as server:
        generator = OpenAIGenerator(server.url, "m", retries=3, backoff=0.01, timeout=5)
        with pytest.raises(GenerationError, match=r"failed after 1 attempt\(s\) \(HTTP 400"):
            generator.chat([{"role": "user", "content": "hi"}])
    with _Server([(503, {}), (503, {})]) as server:
        generator = OpenAIGenerator(server.url, "m", retries=1, backoff=0.01, timeout=5)
        with pytest.raises(GenerationError, match=r"after 2 attempt\(s\) \(HTTP 503"):
            generator.chat([{"role": "user", "content": "hi"}])
    with _Server([(200, {"unexpected": True})]) as server:
        with pytest.raises(GenerationError, match="without choices"):
            OpenAIGenerator(server.url, "m", timeout=5).chat([{"role": "user", "content": "hi"}])


def test_openai_generator_unreachable_and_unconfigured(monkeypatch):
    generator = OpenAIGenerator("http://127.0.0.1:9/v1", "m", retries=1, backoff=0.01, timeout=1)
    with pytest.raises(GenerationError, match="127.0.0.1:9.*2 attempt"):
        generator.chat([{"role": "user", "content": "hi"}])
    for name in ("RAMP_OPENAI_MODEL", "OPENAI_MODEL"):
        monkeypatch.delenv(name, raising=False)
    with pytest.raises(GenerationError, match="RAMP_OPENAI_MODEL"):
        make_generator("openai")


@pytest.fixture(scope="module")
def tiny_lm(tmp_path_factory):
    """A one-layer GPT-2 with a small byte-level BPE tokenizer, saved like a real checkpoint."""
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import GPT2Config, GPT2LMHeadModel, PreTrainedTokenizerFast

    tok = Tokenizer(models.BPE(unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(vocab_size=400, special_tokens=["<unk>", "<eos>"],
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet())
    tok.train_from_iterator([API_DOC, "obj = detect('the red block')[0]\npick_place(obj, bowl)\n"], trainer)
    tokenizer = PreTrainedTokenizerFast(tokenizer_object=tok, eos_token="<eos>", unk_token="<unk>")
    path = tmp_path_factory.mktemp("tiny_gpt2")
    tokenizer.save_pretrained(path)
    config = GPT2Config(vocab_size=len(tokenizer), n_positions=4096, n_embd=32, n_layer=1, n_head=2,
                        bos_token_id=1, eos_token_id=1)
    GPT2LMHeadModel(config).save_pretrained(path)
    return path


def test_hf_generator_with_a_tiny_model(tiny_lm, codebase):
    generator = make_generator(f"hf:{tiny_lm}")
    assert isinstance(generator, HFGenerator)
    generator.max_new_tokens = 6
    code = generator.generate(_prompt(codebase, "put the cup into the bowl", ["visual_manipulation_box"]))
    assert isinstance(code, str) and code.endswith("\n")
    assert isinstance(generator.chat([{"role": "user", "content": "put the cup into the bowl"}]), str)


def test_hf_generator_missing_folder(tmp_path):
    with pytest.raises(GenerationError, match="model folder not found"):
        HFGenerator(tmp_path / "nope")


def test_unknown_generator():
    with pytest.raises(GenerationError, match="unknown generator 'gpt9'"):
        make_generator("gpt9")
