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
from semkg.episodes import CountTable
from semkg.export import export_kb
from semkg.kb import KnowledgeBase
from semkg.rdf import kb_to_graph, read_kb, write_kb
from semkg.validate import validate_graph

SUFFIXES = [".ttl", ".nt", ".jsonld", ".rdf"]
ARRAYS = ("labels_", "confidence_", "mean_", "masses_", "lower_", "upper_", "undecided_",
          "episodes_needed_")  # fmt: skip

NAMES = st.text(
    alphabet=st.sampled_from(list("abcXYZ 09_-\"'{}#\\é→日") + ["\t"]), min_size=1, max_size=10
).filter(lambda s: s.strip() != "")


@st.composite
def kbs(draw: st.DrawFn) -> KnowledgeBase:
    actions = draw(st.lists(NAMES, min_size=1, max_size=3, unique=True))
    objects = draw(st.lists(NAMES, min_size=1, max_size=4, unique=True))
    shape = (len(actions), len(objects))
    size = shape[0] * shape[1]
    n = np.array(draw(st.lists(st.integers(0, 30), min_size=size, max_size=size))).reshape(shape)
    fractions = draw(st.lists(st.floats(0, 1), min_size=4 * size, max_size=4 * size))
    f = np.array(fractions).reshape(shape + (4,))
    involved = np.floor(f[..., 0] * n).astype(np.int64)
    criteria = [np.floor(f[..., c] * involved).astype(np.int64) for c in (1, 2, 3)]
    criteria[0] = np.maximum(criteria[0], involved)  # some criterion reaches k_any
    table = CountTable(tuple(actions), tuple(objects), n, *criteria, involved)
    kb = KnowledgeBase(
        rule=draw(st.sampled_from(["bayes", "thesis"])),
        prior=draw(st.sampled_from(["hierarchical", "uniform", "jeffreys", "0.7,2.5"])),
        action_prior=draw(st.sampled_from(["uniform", "episodes"])),
        required=draw(st.sampled_from([0.9, 0.8])),
        not_required=draw(st.sampled_from([0.3, 0.1])),
    )
    return kb.fit(table)


def _same(a: KnowledgeBase, b: KnowledgeBase) -> None:
    assert b.equals(a)
    assert (b.actions, b.objects) == (a.actions, a.objects)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(b, name), getattr(a, name))


@settings(max_examples=25, deadline=None)
@given(kb=kbs(), chain=st.permutations(SUFFIXES))
def test_chains_of_serialisations_give_the_same_kb(kb: KnowledgeBase, chain: list[str]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        current = kb
        for step, suffix in enumerate(chain):
            current = read_kb(write_kb(current, Path(folder) / f"kb{step}{suffix}"))
            _same(kb, current)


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
        rows = sparql.run(backend, "objects_for_action", actionLabel=action).rows
        assert [r["objectLabel"] for r in rows] == [
            o.object for o in kb.objects_for(action).objects
        ]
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
