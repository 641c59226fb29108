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

Each demonstration is indexed by several texts (`Program.index_texts`: its templates filled
with real slot values, and its annotation); a retriever scores every text and a
demonstration keeps its best, so an instruction the codebase holds ranks its demonstration
first. Coarse scores are put on [0, 1] before they are mixed (`coarse_scale`).

Re-planning: `plan(instruction, attempts=[...])` plans again after failed attempts (the
program and what went wrong, `Attempt`). The prompt then holds one more demonstration of the
ranking per failed attempt (up to K) and the failed programs with their errors; the template
generator fills the most relevant demonstration it has not tried yet.

One departure from the paper: it gives the coarse retriever the raw instruction and
only the reranker the rewrite. Here the rewrite feeds both, because with an offline
rule rewriter the politeness words of a paraphrase ("could you please, if it's not
too much trouble") otherwise dominate TF-IDF and BM25 (tests/ramp measure both).
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from typing import Any, Iterable, Literal, Sequence

import numpy as np

from gcmp.config import config_error
from gcmp.errors import GcmpError
from ramp_lite.codebase import Codebase, Program, load_codebase
from ramp_lite.generators import Generator, TemplateGenerator
from ramp_lite.grammar import default_grammar
from ramp_lite.prompt import Attempt, Prompt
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
    top: Program | None = None  # the best-ranked demonstration (None: w/o RAMP, nothing is ranked)

    def tasks(self) -> list[str]:
        """The tasks (or distractor domains) of the chosen demonstrations."""
        return [p.task for p in self.demonstrations]

    def top1(self, task: str) -> bool | None:
        """Whether the best-ranked demonstration is one of `task` (None without a ranking)."""
        return None if self.top is None else self.top.task == task

    def recall(self, task: str) -> bool:
        """Whether a demonstration of `task` is among the k in the prompt (recall@k)."""
        return task in self.tasks()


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
        needs_encoder = self.config.ramp and (self.config.rerank or self.config.retriever == "sbert")
        self.encoder = (encoder or load_encoder()) if needs_encoder else encoder
        # SentenceBERT compares wordings without object names (`SlotGrammar.generic`); TF-IDF and
        # BM25 index the filled instructions as written, where the wording of each demonstration
        # (place, drop, put) still tells them apart. The reranker sees the rewriter's canonical form.
        self.grammar = default_grammar() if self.encoder is not None else None
        generic = self.config.retriever == "sbert"
        texts = [p.generic_texts if generic else p.index_texts for p in self.codebase]
        self._starts = np.cumsum([0] + [len(t) for t in texts[:-1]])
        self.retriever = (build_retriever(self.config.retriever, [t for ts in texts for t in ts], self.encoder)
                          if self.config.ramp else None)
        self.reranker = None
        if self.encoder is not None:
            self.reranker = Reranker(self.encoder, [[self.rewriter.rewrite(t) for t in p.generic_texts]
                                                    for p in self.codebase])

    def _generic(self, query: str) -> str:
        return self.grammar.generic(query) if self.grammar is not None else query

    def coarse_scores(self, query: str) -> np.ndarray:
        """Per demonstration, the coarse retriever's best score over its texts, on [0, 1]."""
        per_text = self.retriever.scores(self._generic(query) if self.config.retriever == "sbert" else query)
        return coarse_scale(self.config.retriever, np.maximum.reduceat(per_text, self._starts))

    def retrieve(self, instruction: str) -> Retrieval:
        """Rank the codebase for `instruction` and choose the k demonstrations."""
        cfg = self.config
        if not instruction.strip():
            raise GcmpError("the instruction is empty")
        if not cfg.ramp:
            rng = random.Random(f"{cfg.seed}:{instruction}")
            picked = rng.sample(range(len(self.codebase)), cfg.k)
            ranked = [Ranked(i, 0.0, None, None) for i in picked]
            return Retrieval(instruction, None, ranked, [self.codebase[i] for i in picked])

        rewritten = self.rewriter.rewrite(instruction) if cfg.rewrite else None
        query = rewritten if rewritten is not None else instruction
        if cfg.coarse:
            scores = self.coarse_scores(query)
            candidates = top_k(scores, cfg.K)
            coarse = [float(scores[i]) for i in candidates]
        else:
            candidates, coarse = list(range(len(self.codebase))), None

        if cfg.rerank:
            ranked = self.reranker.rerank(self._generic(query), candidates, coarse, cfg.lam)
        else:
            ranked = [Ranked(i, s, s, None) for i, s in zip(candidates, coarse)]
        return Retrieval(instruction, rewritten, ranked, self._demonstrations(ranked, cfg.k),
                         self.codebase[ranked[0].index])

    def _demonstrations(self, ranked: list[Ranked], k: int) -> list[Program]:
        chosen = [self.codebase[r.index] for r in ranked[:k]]
        # with the reranker: most relevant last; without it: as retrieved, best first
        return list(reversed(chosen)) if self.config.rerank else chosen

    def plan(self, instruction: str, image: Any = None, attempts: Sequence[Attempt] = (),
             retrieval: Retrieval | None = None, images: dict[str, Any] | None = None) -> Plan:
        """Retrieve (unless `retrieval` is given), build the prompt and generate the program (with
        the scene `image` and the instruction's own pictures `images`, by slot, for multimodal
        generators).

        After failed `attempts` the prompt holds one more demonstration per attempt and the
        failed programs with their errors.
        """
        retrieval = retrieval or self.retrieve(instruction)
        demonstrations = retrieval.demonstrations
        if attempts and self.config.ramp:
            more = min(self.config.k + len(attempts), len(retrieval.ranked))
            demonstrations = self._demonstrations(retrieval.ranked, more)
        prompt = Prompt(instruction=instruction, demonstrations=demonstrations, rewritten=retrieval.rewritten,
                        image=image, images=dict(images or {}), attempts=list(attempts))
        return Plan(self.generator.generate(prompt), prompt, retrieval)


def coarse_scale(retriever: str, scores: np.ndarray) -> np.ndarray:
    """Coarse scores on [0, 1]: cosines (TF-IDF, SBERT) clipped at 0, BM25 divided by its best score."""
    scores = np.asarray(scores, dtype=np.float64)
    if retriever == "bm25":
        best = scores.max() if scores.size else 0.0
        return scores / best if best > 0 else np.zeros_like(scores)
    return np.clip(scores, 0.0, 1.0)


@dataclass(frozen=True)
class RetrievalScore:
    """Top-1 task accuracy and recall@k of a planner over labelled instructions."""

    queries: int
    top1: float | None  # None without a ranking (w/o RAMP)
    recall: float
    k: int

    def to_dict(self) -> dict:
        return {"queries": self.queries, "top1_accuracy": self.top1, "recall_at_k": self.recall, "k": self.k}


def retrieval_scores(planner: Planner, labelled: Iterable[tuple[str, str]]) -> RetrievalScore:
    """Top-1 task accuracy (the best-ranked demonstration is of the task) and recall@k (one of the
    k in the prompt is) over `(instruction, task)` pairs."""
    top1, recall = [], []
    for instruction, task in labelled:
        retrieval = planner.retrieve(instruction)
        top1.append(retrieval.top1(task))
        recall.append(retrieval.recall(task))
    if not recall:
        raise GcmpError("retrieval_scores: no instructions given")
    has_top = all(t is not None for t in top1)
    return RetrievalScore(len(recall), sum(top1) / len(top1) if has_top else None, sum(recall) / len(recall),
                          planner.config.k)
