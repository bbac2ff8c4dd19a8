"""Property tests: every serialisation and every store gives back the same KB.

Complements ``tests/test_rdf.py`` with names that stress escaping (quotes,
braces, '#', backslashes, non-ASCII, UpperCamel clashes), the "episodes"
action prior, chains of serialisations, the exports, and the SPARQL answers
on both local engines.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from semkg import sparql
from semkg.episodes import CountTable, EpisodeSet
from semkg.export import export_kb
from semkg.kb import KnowledgeBase
from semkg.namespace import SEMKG_IRI
from semkg.rdf import kb_to_graph, read_kb, write_kb
from semkg.taxonomy import Taxonomy, expand_episodes
from semkg.validate import validate_graph

SUFFIXES = [".ttl", ".nt", ".jsonld", ".rdf"]
ARRAYS = ("labels_", "confidence_", "mean_", "masses_", "lower_", "upper_", "undecided_",
          "episodes_needed_")  # fmt: skip

NAMES = st.text(
    alphabet=st.sampled_from(list("abcXYZ 09_-\"'{}#\\é→日") + ["\t"]), min_size=1, max_size=10
).filter(lambda s: s.strip() != "")


def _settings(draw: st.DrawFn) -> dict[str, object]:
    return {
        "rule": draw(st.sampled_from(["bayes", "thesis"])),
        "prior": draw(st.sampled_from(["hierarchical", "uniform", "jeffreys", "0.7,2.5"])),
        "action_prior": draw(st.sampled_from(["uniform", "episodes"])),
        "required": draw(st.sampled_from([0.9, 0.8])),
        "not_required": draw(st.sampled_from([0.3, 0.1])),
    }


def _counts(draw: st.DrawFn, actions: list[str], objects: list[str]) -> CountTable:
    shape = (len(actions), len(objects))
    size = shape[0] * shape[1]
    n = np.array(draw(st.lists(st.integers(0, 30), min_size=size, max_size=size))).reshape(shape)
    fractions = draw(st.lists(st.floats(0, 1), min_size=4 * size, max_size=4 * size))
    f = np.array(fractions).reshape(shape + (4,))
    involved = np.floor(f[..., 0] * n).astype(np.int64)
    criteria = [np.floor(f[..., c] * involved).astype(np.int64) for c in (1, 2, 3)]
    criteria[0] = np.maximum(criteria[0], involved)  # some criterion reaches k_any
    return CountTable(tuple(actions), tuple(objects), n, *criteria, involved)


def _episodes(draw: st.DrawFn, actions: list[str], objects: list[str]) -> EpisodeSet:
    count = draw(st.integers(1, 12))
    bits = st.lists(st.booleans(), min_size=count * len(objects) * 4)
    drawn = np.array(draw(bits)[: count * len(objects) * 4], bool)
    present = drawn[: count * len(objects)].reshape(count, len(objects))
    flags = drawn[count * len(objects) :].reshape(count, len(objects), 3) & present[..., None]
    return EpisodeSet(
        episode_ids=tuple(f"e{e}" for e in range(count)),
        actions=tuple(actions),
        objects=tuple(objects),
        action_index=np.array(
            draw(st.lists(st.integers(0, len(actions) - 1), min_size=count, max_size=count)),
            np.intp,
        ),
        participants=("",) * count,
        scenes=("",) * count,
        present=present,
        flags=flags,
    )


@st.composite
def taxonomies(draw: st.DrawFn, objects: list[str]) -> Taxonomy:
    """Acyclic taxonomies over the objects and classes no episode observes
    (parents only further along one random order of the classes)."""
    extra = [n for n in draw(st.lists(NAMES, max_size=3, unique=True)) if n not in objects]
    order = draw(st.permutations(objects + extra))
    parents: dict[str, tuple[str, ...]] = {}
    for position, child in enumerate(order[:-1]):
        later = order[position + 1 :]
        chosen = draw(st.lists(st.sampled_from(later), max_size=2, unique=True))
        if chosen:
            parents[child] = tuple(chosen)
    return Taxonomy(parents)


@st.composite
def fitted(draw: st.DrawFn) -> tuple[KnowledgeBase, CountTable | EpisodeSet]:
    """KBs from counts, or from episodes with a taxonomy (some naming classes
    no episode observes); some with pseudo-counts; each with its evidence."""
    actions = draw(st.lists(NAMES, min_size=1, max_size=3, unique=True))
    objects = draw(st.lists(NAMES, min_size=1, max_size=4, unique=True))
    settings = _settings(draw)
    data: CountTable | EpisodeSet
    if draw(st.booleans()):
        data, names = _counts(draw, actions, objects), objects
    else:
        taxonomy = draw(taxonomies(objects))
        data = _episodes(draw, actions, objects)
        names = list(expand_episodes(data, taxonomy).objects)
        settings["taxonomy"] = taxonomy
    pairs = draw(st.lists(st.tuples(st.sampled_from(actions), st.sampled_from(names)), max_size=2))
    weights = st.floats(0, 5, allow_nan=False)
    settings["pseudo_counts"] = {pair: (draw(weights), draw(weights)) for pair in pairs} or None
    return KnowledgeBase(**settings).fit(data), data  # type: ignore[arg-type]


def kbs() -> st.SearchStrategy[KnowledgeBase]:
    return fitted().map(lambda pair: pair[0])


def _same(a: KnowledgeBase, b: KnowledgeBase) -> None:
    assert b.equals(a)
    assert _links(b) == _links(a) and b.nonzero_pseudo_counts() == a.nonzero_pseudo_counts()
    assert (b.actions, b.objects) == (a.actions, a.objects)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))


def _links(kb: KnowledgeBase) -> list[tuple[str, str]]:
    return sorted(kb.taxonomy_.links()) if kb.taxonomy_ is not None else []


@settings(max_examples=25, deadline=None)
@given(kb=kbs(), chain=st.permutations(SUFFIXES))
def test_chains_of_serialisations_give_the_same_kb(kb: KnowledgeBase, chain: list[str]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        current = kb
        for step, suffix in enumerate(chain):
            current = read_kb(write_kb(current, Path(folder) / f"kb{step}{suffix}"))
            _same(kb, current)


@settings(max_examples=25, deadline=None)
@given(case=fitted(), suffix=st.sampled_from(SUFFIXES))
def test_parameters_read_back_refit_the_same_kb(
    case: tuple[KnowledgeBase, CountTable | EpisodeSet], suffix: str
) -> None:
    """What a file records is enough to refit its KB from the same evidence."""
    kb, evidence = case
    with tempfile.TemporaryDirectory() as folder:
        back = read_kb(write_kb(kb, Path(folder) / f"kb{suffix}"))
    refit = KnowledgeBase(**back.get_params()).fit(evidence)
    _same(kb, refit)
    assert refit.objects == kb.objects


@settings(max_examples=15, deadline=None)
@given(
    kb=kbs(),
    target=st.sampled_from(
        [("ttl", ".ttl"), ("nt", ".nt"), ("jsonld", ".jsonld"), ("xml", ".rdf")]
    ),
)
def test_exports_read_back(kb: KnowledgeBase, target: tuple[str, str]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        _same(kb, read_kb(export_kb(kb, Path(folder) / f"kb{target[1]}", to=target[0])))


@settings(max_examples=15, deadline=None)
@given(kb=kbs())
def test_engines_agree_with_the_api_on_random_kbs(kb: KnowledgeBase) -> None:
    backends = [sparql.open_kb(kb, engine=e) for e in ("rdflib", "oxigraph")]
    action, obj = kb.actions[0], kb.objects[-1]
    for backend in backends:
        rows = sparql.run(backend, "objects_for_action", actionLabel=action, all=True).rows
        assert [r["objectLabel"] for r in rows] == [
            o.object for o in kb.objects_for(action).objects
        ]
        relevant = sparql.run(backend, "objects_for_action", actionLabel=action).rows
        assert relevant == tuple(
            r for r in rows if r["level"] != SEMKG_IRI + "NotRequired" or r["undecided"]
        )
        ranked = sparql.run(
            backend, "actions_for_objects", objectLabel=[obj], closedWorld=True
        ).rows
        # Actions without any episode have probability 0: the query leaves them out.
        api = [a for a in kb.actions_for([obj], closed_world=True).actions if a.probability > 0]
        np.testing.assert_allclose(
            [r["logScore"] for r in ranked], [a.log_score for a in api], rtol=1e-10, atol=1e-10
        )
        assert sorted(r["actionLabel"] for r in ranked) == sorted(a.action for a in api)


@settings(max_examples=5, deadline=None)
@given(kb=kbs())
def test_random_kbs_conform_to_the_shapes(kb: KnowledgeBase) -> None:
    report = validate_graph(kb_to_graph(kb))
    assert report.conforms, report.lines()
