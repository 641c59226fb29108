"""Coarse retrievers, the reranker and the RAMP planner's retrieval (with its ablations)."""

from __future__ import annotations

import numpy as np
import pytest

from gcmp.errors import ConfigError, GcmpError
from ramp_lite.instruction_sets import labelled_instructions
from ramp_lite.planner import Planner, PlannerConfig, coarse_scale, retrieval_scores
from ramp_lite.reranker import Reranker
from ramp_lite.retriever import TfidfRetriever, build_retriever, top_k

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


def test_tfidf_equals_scikit_learn(codebase):
    """The numpy TF-IDF gives scikit-learn's TfidfVectorizer cosines (to rounding: the sums run in
    another order)."""
    from sklearn.feature_extraction.text import TfidfVectorizer

    texts = [t for p in codebase for t in p.index_texts]
    ours = TfidfRetriever(texts)
    vectorizer = TfidfVectorizer()
    matrix = vectorizer.fit_transform(texts)
    for query in ("put the red block into the green bowl", "Rotate the letter-M 30 degrees!", "zzz qqq"):
        theirs = (matrix @ vectorizer.transform([query]).T).toarray().ravel()
        assert np.allclose(ours.scores(query), theirs, rtol=0, atol=1e-12)


def test_coarse_scores_are_put_on_an_absolute_scale():
    assert np.array_equal(coarse_scale("bm25", np.array([2.0, 8.0, 4.0])), [0.25, 1.0, 0.5])
    assert np.array_equal(coarse_scale("bm25", np.zeros(3)), np.zeros(3))
    assert np.array_equal(coarse_scale("sbert", np.array([-0.2, 0.5, 1.0])), [0.0, 0.5, 1.0])


def test_reranker_mixes_coarse_and_fine(encoder):
    reranker = Reranker(encoder, [[d] for d in DOCS])
    query, candidates = "put the cup into the bowl", [0, 1, 2]
    coarse = [0.0, 1.0, 0.5]  # the coarse scores favour the wrong document
    assert reranker.rerank(query, candidates, coarse, lam=0.0)[0].index == 0  # fine only
    assert reranker.rerank(query, candidates, coarse, lam=1.0)[0].index == 1  # coarse only
    ranked = reranker.rerank(query, candidates, coarse, lam=0.25)
    assert [r.score for r in ranked] == sorted((r.score for r in ranked), reverse=True)
    cosines = encoder.encode(DOCS[:3]) @ encoder.encode([query])[0]
    for r in ranked:  # absolute scores, mixed as they are: no standardising over the candidates
        assert r.cr == coarse[r.index] and r.fr == pytest.approx(max(0.0, float(cosines[r.index])), abs=1e-6)
        assert r.score == pytest.approx(0.25 * r.cr + 0.75 * r.fr)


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
    scores = planner.coarse_scores(planner.rewriter.rewrite("rotate the red block by 30 degrees"))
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


def test_empty_instruction_is_an_error(codebase):
    with pytest.raises(GcmpError, match="the instruction is empty"):
        Planner(PlannerConfig(rerank=False), codebase=codebase).retrieve("  \t ")


@pytest.mark.parametrize("name", ["tfidf", "bm25", "sbert"])
def test_the_docs_example_ranks_its_demonstration_first(name, encoder, codebase):
    """The codebase holds "put the red block into the green bowl": its demonstration ranks first."""
    retrieval = Planner(PlannerConfig(retriever=name), codebase=codebase, encoder=encoder).retrieve(
        "put the red block into the green bowl")
    assert retrieval.top.id == "visual_manipulation_box" and retrieval.top1("visual_manipulation")
    assert retrieval.demonstrations[-1].id == "visual_manipulation_box"


@pytest.mark.parametrize("name", ["tfidf", "sbert"])
def test_an_indexed_instruction_retrieves_its_task(name, encoder, codebase):
    planner = Planner(PlannerConfig(retriever=name), codebase=codebase, encoder=encoder)
    for program in codebase:
        if not program.distractor:
            for text in program.index_texts[:len(program.templates)]:
                assert planner.retrieve(text).top.task == program.task, (program.id, text)


def _labelled(queries, kind):
    return [(q, task) for task, sets in queries.items() for q in sets[kind]]


# Measured on the suite's plain, enriched and VIMA-Bench-worded instructions (bench/ramp.py, 5
# episodes per task, 598 instructions): top-1 task accuracy 100% with each retriever. The
# issue's targets: >= 98% TF-IDF, >= 95% SBERT.
@pytest.mark.parametrize("name, target", [("tfidf", 0.98), ("bm25", 0.95), ("sbert", 0.95)])
def test_top1_task_accuracy_on_the_suite_and_vima_wordings(name, target, encoder, codebase, suite_for_retrieval):
    labelled = [(x.instruction, x.task) for x in labelled_instructions(suite_for_retrieval, 2)]
    assert {x.wording for x in labelled_instructions(suite_for_retrieval, 1)} == {"plain", "enriched", "vima"}
    score = retrieval_scores(Planner(PlannerConfig(retriever=name), codebase=codebase, encoder=encoder), labelled)
    assert score.top1 >= target and score.recall >= score.top1


@pytest.mark.parametrize("name", ["tfidf", "bm25", "sbert"])
def test_look_alike_tasks_retrieve_their_own_demonstration(name, encoder, codebase, suite_for_retrieval):
    """The pairs bench/ramp.py found confused (novel_adj_and_noun -> novel_adj / novel_noun,
    sweep_without_touching -> sweep_without_exceeding, 24 of 598 instructions with TF-IDF) now rank
    the instruction's own task first."""
    planner = Planner(PlannerConfig(retriever=name), codebase=codebase, encoder=encoder)
    for task in ("novel_adj_and_noun", "sweep_without_touching", "novel_adj", "novel_noun", "scene_understanding"):
        for seed in range(3):
            episode = suite_for_retrieval.episode(task, seed)
            for text in (episode.plain, episode.enriched):
                assert planner.retrieve(text).top.task == task, (name, text)


# Measured on tests/ramp/queries.yaml (24 plain, 32 paraphrased instructions), top-1 task accuracy:
# tfidf 100% / 100%, bm25 100% / 100%, sbert 95.8% / 96.9% (plain / paraphrased).
@pytest.mark.parametrize("name, plain, paraphrased", [("tfidf", 0.95, 0.95), ("bm25", 0.95, 0.95),
                                                      ("sbert", 0.9, 0.9)])
def test_retrieval_on_hand_written_queries(name, plain, paraphrased, encoder, codebase, queries):
    planner = Planner(PlannerConfig(retriever=name), codebase=codebase, encoder=encoder)
    assert retrieval_scores(planner, _labelled(queries, "plain")).top1 >= plain
    assert retrieval_scores(planner, _labelled(queries, "paraphrased")).top1 >= paraphrased


def test_ablations_do_not_beat_full_ramp(encoder, codebase, queries):
    labelled = _labelled(queries, "paraphrased")
    full = retrieval_scores(Planner(PlannerConfig(), codebase=codebase, encoder=encoder), labelled)
    for change in ({"coarse": False}, {"rewrite": False}):
        ablated = retrieval_scores(Planner(PlannerConfig(**change), codebase=codebase, encoder=encoder), labelled)
        assert full.top1 >= ablated.top1 and full.recall >= ablated.recall
    no_ramp = retrieval_scores(Planner(PlannerConfig(ramp=False), codebase=codebase), labelled)
    assert no_ramp.top1 is None and full.recall > no_ramp.recall + 0.5
