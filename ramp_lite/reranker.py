"""Fine reranker of RAMP: SentenceBERT similarity of the rewritten query and each candidate.

Paper: Score_FR = Sigmoid(SentenceBERT([x̂_que, x_C])), Score = λ·CR + (1−λ)·FR. With a
bi-encoder the pair score is the cosine of the two embeddings; a candidate is the texts it is
indexed by (put into the rewriter's canonical form) and scores its best one, so an instruction
the codebase holds scores 1.

Both scores are mixed on an absolute scale in [0, 1]: cosines below 0 count as 0, and a coarse
score without a bound (BM25) is divided by the best score of the codebase. The paper's sigmoid
would only compress that scale; an earlier version standardised each score over the K
candidates (z-score) before the sigmoid, which turned a gap of 0.01 between two candidates
into a whole standard deviation and let a near-tie of the coarse retriever outvote a clear
fine score.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ramp_lite.retriever import SentenceEncoder


@dataclass(frozen=True)
class Ranked:
    """One candidate after reranking: its index in the codebase and its scores."""

    index: int
    score: float
    cr: float | None
    fr: float | None


class Reranker:
    """SentenceBERT reranker over candidates, each given as the texts it is indexed by."""

    def __init__(self, encoder: SentenceEncoder, texts: Sequence[Sequence[str]]):
        self.encoder = encoder
        self.texts = [list(t) for t in texts]

    def fine_scores(self, query: str, candidates: Sequence[int]) -> np.ndarray:
        """Per candidate, the best cosine similarity (at least 0) of `query` to one of its texts."""
        q = self.encoder.encode([query])[0]
        return np.array([max(0.0, float((self.encoder.encode(self.texts[i]) @ q).max())) for i in candidates])

    def rerank(self, query: str, candidates: Sequence[int], coarse: Sequence[float] | None,
               lam: float) -> list[Ranked]:
        """Candidates ordered best first by λ·CR + (1−λ)·FR (FR alone when `coarse` is None);
        `coarse` must already lie in [0, 1]."""
        fr = self.fine_scores(query, candidates)
        if coarse is None:
            final, cr = fr, [None] * len(candidates)
        else:
            cr = list(np.asarray(coarse, dtype=np.float64))
            final = lam * np.asarray(cr) + (1.0 - lam) * fr
        order = np.argsort(-final, kind="stable")
        return [Ranked(int(candidates[i]), float(final[i]), None if cr[i] is None else float(cr[i]), float(fr[i]))
                for i in order]
