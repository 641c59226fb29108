"""Coarse retrievers, the reranker and the RAMP planner's retrieval (with its ablations)."""

from __future__ import annotations

import numpy as np
import pytest

from gcmp.errors import ConfigError, GcmpError
from ramp_lite.planner import Planner, PlannerConfig, retrieval_accuracy
from ramp_lite.reranker import Reranker, sigmoid_normalize
from ramp_lite.retriever import build_retriever, top_k

DOCS = ["put the object into the container", "rotate the object by 90 degrees", "open the drawer",
        "stack the block on top of the block"]


@pytest.mark.parametrize("name", ["tfidf", "bm25", "sbert"])
def test_retrievers_rank_the_matching_document_first(name, encoder):
    retriever = build_retriever(name, DOCS, encoder)
    scores = retriever.scores("please rotate the star by 45 degrees")
    assert scores.shape == (len(DOCS),)
    assert top_k(scores, 2)[0] == 1
    assert top_k(retriever.scores("open the top drawer"), 1) == [2]


def test_unknown_retriever():
    with pytest.raises(GcmpError, match="unknown retriever 'dense'"):
        build_retriever("dense", DOCS)


def test_sigmoid_normalize_makes_scales_comparable():
    small, large = sigmoid_normalize([0.1, 0.2, 0.3]), sigmoid_normalize([10.0, 20.0, 30.0])
    assert np.allclose(small, large)
    assert np.all((small > 0) & (small < 1)) and small[2] > small[1] > small[0]
    assert np.allclose(sigmoid_normalize([3.0, 3.0]), 0.5)


def test_reranker_mixes_coarse_and_fine(encoder):
    reranker = Reranker(encoder, [[d] for d in DOCS])
    query, candidates = "put the cup into the bowl", [0, 1, 2]
    coarse = [0.0, 1.0, 0.5]  # the coarse scores favour the wrong document
    assert reranker.rerank(query, candidates, coarse, lam=0.0)[0].index == 0  # fine only
    assert reranker.rerank(query, candidates, coarse, lam=1.0)[0].index == 1  # coarse only
    ranked = reranker.rerank(query, candidates, coarse, lam=0.25)
    assert [r.score for r in ranked] == sorted((r.score for r in ranked), reverse=True)
    best = ranked[0]
    assert best.score == pytest.approx(0.25 * best.cr + 0.75 * best.fr)


def test_config_is_validated():
    with pytest.raises(ConfigError, match="'k'"):
        Planner(PlannerConfig(K=3, k=4))
    with pytest.raises(ConfigError, match="'lam'"):
        Planner(PlannerConfig(lam=1.5))
    with pytest.raises(ConfigError, match="'rerank'"):
        Planner(PlannerConfig(coarse=False, rerank=False))


def test_demonstrations_most_relevant_last(encoder, codebase):
    planner = Planner(PlannerConfig(), codebase=codebase, encoder=encoder)
    retrieval = planner.retrieve("Could you please rotate the red block by 30 degrees?")
    assert retrieval.rewritten == "rotate the red block by 30 degrees"
    assert len(retrieval.ranked) == 5 and len(retrieval.demonstrations) == 2
    best = codebase[retrieval.ranked[0].index]
    assert retrieval.demonstrations[-1] is best and best.task == "rotate"


def test_without_reranker_keeps_coarse_order(encoder, codebase):
    planner = Planner(PlannerConfig(rerank=False), codebase=codebase, encoder=encoder)
    retrieval = planner.retrieve("rotate the red block by 30 degrees")
    scores = planner.retriever.scores(planner.rewriter.rewrite("rotate the red block by 30 degrees"))
    assert [r.index for r in retrieval.ranked] == top_k(scores, 5)
    assert retrieval.demonstrations[0] is codebase[retrieval.ranked[0].index]  # best first: unreordered


def test_without_coarse_ranks_the_whole_codebase(encoder, codebase):
    planner = Planner(PlannerConfig(coarse=False), codebase=codebase, encoder=encoder)
    retrieval = planner.retrieve("rotate the red block by 30 degrees")
    assert len(retrieval.ranked) == len(codebase) and all(r.cr is None for r in retrieval.ranked)


def test_without_ramp_is_random_but_repeatable(codebase):
    planner = Planner(PlannerConfig(ramp=False, seed=3), codebase=codebase)
    first = planner.retrieve("put the red block into the green bowl").demonstrations
    assert first == planner.retrieve("put the red block into the green bowl").demonstrations
    assert len(first) == 2 and planner.encoder is None  # no model needed


def _labelled(queries, kind):
    return [(q, task) for task, sets in queries.items() for q in sets[kind]]


# Measured on tests/ramp/queries.yaml (24 plain, 32 paraphrased instructions):
# tfidf 100% / 100%, bm25 87.5% / 87.5%, sbert 75.0% / 81.3% (plain / paraphrased).
@pytest.mark.parametrize("name, plain, paraphrased", [("tfidf", 0.95, 0.95), ("bm25", 0.80, 0.80),
                                                      ("sbert", 0.70, 0.75)])
def test_retrieval_accuracy(name, plain, paraphrased, encoder, codebase, queries):
    planner = Planner(PlannerConfig(retriever=name), codebase=codebase, encoder=encoder)
    assert retrieval_accuracy(planner, _labelled(queries, "plain")) >= plain
    assert retrieval_accuracy(planner, _labelled(queries, "paraphrased")) >= paraphrased


def test_ablations_hurt_retrieval(encoder, codebase, queries):
    labelled = _labelled(queries, "paraphrased")
    full = retrieval_accuracy(Planner(PlannerConfig(), codebase=codebase, encoder=encoder), labelled)
    no_cr = retrieval_accuracy(Planner(PlannerConfig(coarse=False), codebase=codebase, encoder=encoder), labelled)
    no_ir = retrieval_accuracy(Planner(PlannerConfig(rewrite=False), codebase=codebase, encoder=encoder), labelled)
    no_ramp = retrieval_accuracy(Planner(PlannerConfig(ramp=False), codebase=codebase), labelled)
    assert full > no_cr and full > no_ir and full > no_ramp + 0.5
