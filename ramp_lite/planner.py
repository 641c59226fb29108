"""RAMP: coarse retrieval, instruction rewriting, fine reranking, prompt, generation.

`Planner.retrieve(instruction)` ranks the codebase and picks the k demonstrations;
`Planner.plan(instruction, image)` also builds the prompt and generates the program.
`PlannerConfig` switches the parts off for the paper's ablations (its retriever-ablation table):

- `coarse=False` (w/o CR): no coarse retriever; the reranker orders the whole codebase.
- `rewrite=False` (w/o IR): retrieval and reranking see the raw instruction.
- `rerank=False` (w/o SR): the coarse top-k, in the coarse order (best first), unreordered.
- `ramp=False` (w/o RAMP): k demonstrations drawn at random (seeded by `seed` and the
  instruction, so runs repeat).

With the reranker on, demonstrations go into the prompt most relevant last.

One departure from the paper: it gives the coarse retriever the raw instruction and
only the reranker the rewrite. Here the rewrite feeds both, because with an offline
rule rewriter the politeness words of a paraphrase ("could you please, if it's not
too much trouble") otherwise dominate TF-IDF and BM25 (tests/ramp measure both).
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Any, Iterable, Literal

from gcmp.config import config_error
from gcmp.errors import GcmpError
from ramp_lite.codebase import Codebase, Program, load_codebase
from ramp_lite.generators import Generator, TemplateGenerator
from ramp_lite.prompt import Prompt
from ramp_lite.reranker import Ranked, Reranker
from ramp_lite.retriever import SentenceEncoder, build_retriever, load_encoder, top_k
from ramp_lite.rewriter import Rewriter, load_rule_rewriter


@dataclass
class PlannerConfig:
    """Settings of the RAMP planner.

    Args:
        retriever: coarse retriever, "tfidf" (the paper's choice), "bm25" or "sbert".
        K: candidates kept by the coarse retriever.
        k: demonstrations put into the prompt.
        lam: weight λ of the coarse score in λ·CR + (1−λ)·FR.
        coarse: use the coarse retriever (False: w/o CR).
        rewrite: retrieve and rerank with the rewritten instruction (False: w/o IR).
        rerank: use the fine reranker (False: w/o SR).
        ramp: retrieve at all (False: w/o RAMP, k random demonstrations).
        seed: seed of the random demonstrations of w/o RAMP.
    """

    retriever: Literal["tfidf", "bm25", "sbert"] = "tfidf"
    K: int = 5
    k: int = 2
    lam: float = 0.25
    coarse: bool = True
    rewrite: bool = True
    rerank: bool = True
    ramp: bool = True
    seed: int = 0

    def validate(self) -> None:
        if self.K < 1:
            raise config_error("K", f"must be at least 1, got {self.K}")
        if not 1 <= self.k <= self.K:
            raise config_error("k", f"must be between 1 and K={self.K}, got {self.k}")
        if not 0.0 <= self.lam <= 1.0:
            raise config_error("lam", f"must be within [0, 1], got {self.lam}")
        if self.ramp and not (self.coarse or self.rerank):
            raise config_error("rerank", "without the coarse retriever the reranker must order the codebase")


@dataclass
class Retrieval:
    """What the planner retrieved for one instruction."""

    instruction: str
    rewritten: str | None
    ranked: list[Ranked]  # best first
    demonstrations: list[Program] = field(default_factory=list)  # in prompt order

    def tasks(self) -> list[str]:
        """The tasks (or distractor domains) of the chosen demonstrations."""
        return [p.task for p in self.demonstrations]


@dataclass
class Plan:
    """A generated program with the retrieval and prompt it came from."""

    code: str
    prompt: Prompt
    retrieval: Retrieval


class Planner:
    """The retrieval-augmented planner over a codebase."""

    def __init__(self, config: PlannerConfig | None = None, codebase: Codebase | None = None,
                 rewriter: Rewriter | None = None, generator: Generator | None = None,
                 encoder: SentenceEncoder | None = None):
        self.config = config or PlannerConfig()
        self.config.validate()
        self.codebase = codebase or load_codebase()
        self.rewriter = rewriter or load_rule_rewriter()
        self.generator = generator or TemplateGenerator()
        documents = self.codebase.documents
        needs_encoder = self.config.ramp and (self.config.rerank or self.config.retriever == "sbert")
        self.encoder = (encoder or load_encoder()) if needs_encoder else encoder
        self.retriever = build_retriever(self.config.retriever, documents, self.encoder) if self.config.ramp else None
        # The reranker compares the (rewritten) query with each phrasing in the rewriter's
        # canonical form; the coarse retriever indexes the phrasings as written, where the
        # wording of each demonstration (place, drop, put) still tells them apart.
        phrasings = [[self.rewriter.rewrite(t) for t in p.phrasings] for p in self.codebase]
        self.reranker = Reranker(self.encoder, phrasings) if self.encoder is not None else None

    def retrieve(self, instruction: str) -> Retrieval:
        """Rank the codebase for `instruction` and choose the k demonstrations."""
        cfg = self.config
        if not cfg.ramp:
            rng = random.Random(f"{cfg.seed}:{instruction}")
            picked = rng.sample(range(len(self.codebase)), cfg.k)
            ranked = [Ranked(i, 0.0, None, None) for i in picked]
            return Retrieval(instruction, None, ranked, [self.codebase[i] for i in picked])

        rewritten = self.rewriter.rewrite(instruction) if cfg.rewrite else None
        query = rewritten if rewritten is not None else instruction
        if cfg.coarse:
            scores = self.retriever.scores(query)
            candidates = top_k(scores, cfg.K)
            coarse = [float(scores[i]) for i in candidates]
        else:
            candidates, coarse = list(range(len(self.codebase))), None

        if cfg.rerank:
            ranked = self.reranker.rerank(query, candidates, coarse, cfg.lam)
            chosen = [self.codebase[r.index] for r in ranked[:cfg.k]]
            demonstrations = list(reversed(chosen))  # most relevant last
        else:
            ranked = [Ranked(i, s, s, None) for i, s in zip(candidates, coarse)]
            demonstrations = [self.codebase[r.index] for r in ranked[:cfg.k]]  # as retrieved, unreordered
        return Retrieval(instruction, rewritten, ranked, demonstrations)

    def plan(self, instruction: str, image: Any = None, images: dict[str, Any] | None = None) -> Plan:
        """Retrieve, build the prompt and generate the program for `instruction` (with the scene
        `image` and the instruction's own pictures `images`, by slot, for multimodal generators)."""
        retrieval = self.retrieve(instruction)
        prompt = Prompt(instruction=instruction, demonstrations=retrieval.demonstrations,
                        rewritten=retrieval.rewritten, image=image, images=dict(images or {}))
        return Plan(self.generator.generate(prompt), prompt, retrieval)


def retrieval_accuracy(planner: Planner, labelled: Iterable[tuple[str, str]]) -> float:
    """Share of `(instruction, task)` pairs whose k demonstrations include one of `task`."""
    hits = [task in planner.retrieve(instruction).tasks() for instruction, task in labelled]
    if not hits:
        raise GcmpError("retrieval_accuracy: no instructions given")
    return sum(hits) / len(hits)
