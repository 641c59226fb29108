"""Fine reranker of RAMP: SentenceBERT similarity of the rewritten query and each candidate.

Paper: Score_FR = Sigmoid(SentenceBERT([x̂_que, x_C])), Score = λ·CR + (1−λ)·FR. With a
bi-encoder the pair score is the cosine of the two embeddings; a candidate is its
phrasings (put into the rewriter's canonical form) and scores its best one. The coarse scores
(TF-IDF cosine, unbounded BM25, SBERT cosine) and the cosines differ in range and
spread, so before mixing, each of the two is standardised over the candidates being
ranked (z-score) and passed through the sigmoid: both then lie in (0, 1) with the same
spread, and λ really weighs the two. Scores equal over all candidates give 0.5.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ramp_lite.retriever import SentenceEncoder


def sigmoid_normalize(scores: Sequence[float]) -> np.ndarray:
    """sigmoid((s - mean) / std) over the given scores; 0.5 for all when they are equal."""
    s = np.asarray(scores, dtype=np.float64)
    std = s.std()
    if s.size == 0 or std < 1e-12:
        return np.full(s.shape, 0.5)
    return 1.0 / (1.0 + np.exp(-(s - s.mean()) / std))


@dataclass(frozen=True)
class Ranked:
    """One candidate after reranking: its index in the codebase and its scores."""

    index: int
    score: float
    cr: float | None
    fr: float | None


class Reranker:
    """SentenceBERT reranker over candidate documents."""

    def __init__(self, encoder: SentenceEncoder, phrasings: Sequence[Sequence[str]]):
        self.encoder = encoder
        self.phrasings = [list(p) for p in phrasings]

    def fine_scores(self, query: str, candidates: Sequence[int]) -> np.ndarray:
        """Per candidate, the best cosine similarity of `query` to one of its phrasings."""
        q = self.encoder.encode([query])[0]
        return np.array([float((self.encoder.encode(self.phrasings[i]) @ q).max()) for i in candidates])

    def rerank(self, query: str, candidates: Sequence[int], coarse: Sequence[float] | None,
               lam: float) -> list[Ranked]:
        """Candidates ordered best first by λ·CR + (1−λ)·FR (FR alone when `coarse` is None)."""
        fr = sigmoid_normalize(self.fine_scores(query, candidates))
        if coarse is None:
            final, cr = fr, [None] * len(candidates)
        else:
            cr = sigmoid_normalize(coarse)
            final = lam * cr + (1.0 - lam) * fr
        order = np.argsort(-final, kind="stable")
        return [Ranked(int(candidates[i]), float(final[i]), None if cr[i] is None else float(cr[i]), float(fr[i]))
                for i in order]
