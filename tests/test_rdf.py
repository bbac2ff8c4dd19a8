"""The KB as KnowRob-style RDF, and back."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rdflib import Graph, Literal, URIRef
from rdflib.namespace import OWL, PROV, RDF, RDFS

from semkg.episodes import CountTable, EpisodeSet
from semkg.errors import ParameterError, RDFFormatError
from semkg.kb import KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE, SEMKG
from semkg.rdf import kb_ntriples, kb_to_graph, read_kb, write_kb
from semkg.taxonomy import Taxonomy

from .crafted import make_episodes

KB = DEFAULT_KB_BASE


def test_shape_follows_the_design(thesis_kb: KnowledgeBase) -> None:
    graph = kb_to_graph(thesis_kb)
    cut_iri, knife_iri = URIRef(KB + "CutTheApple"), URIRef(KB + "Knife")
    assert (cut_iri, RDFS.subClassOf, SEMKG.Action) in graph
    assert (knife_iri, RDFS.subClassOf, SEMKG.Object) in graph
    assert (cut_iri, RDFS.label, Literal("cut the apple", lang="en")) in graph
    node = URIRef(KB + "Involvement_CutTheApple_Knife")
    assert (node, RDF.type, SEMKG.Involvement) in graph
    assert (node, SEMKG.level, SEMKG.Required) in graph
    assert graph.value(node, SEMKG.alpha).toPython() == 31.0
    assert graph.value(node, SEMKG.episodes).toPython() == 30
    # Required pairs become class axioms for DL reasoners; the others do not.
    restrictions = {
        graph.value(r, OWL.someValuesFrom)
        for r in graph.objects(cut_iri, RDFS.subClassOf)
        if (r, RDF.type, OWL.Restriction) in graph
    }
    assert restrictions == {knife_iri, URIRef(KB + "Apple")}
    assert len(list(graph.subjects(RDF.type, SEMKG.Involvement))) == 55
    assert not list(graph.subjects(OWL.complementOf, None))


def test_provenance_records_the_build(thesis_kb: KnowledgeBase) -> None:
    graph = kb_to_graph(thesis_kb)
    (build,) = graph.subjects(RDF.type, PROV.Activity)
    assert graph.value(build, SEMKG.decisionRule) == Literal("bayes")
    assert graph.value(build, SEMKG.requiredThreshold).toPython() == 0.9
    assert graph.value(build, SEMKG.episodeCount).toPython() == 150
    assert str(graph.value(build, PROV.used)).endswith("thesis_study.csv")
    (record,) = graph.subjects(PROV.wasGeneratedBy, build)
    assert (record, RDF.type, PROV.Entity) in graph


@pytest.mark.parametrize("suffix", [".ttl", ".nt", ".jsonld", ".rdf"])
def test_every_serialisation_reads_back_equal(
    thesis_kb: KnowledgeBase, tmp_path: Path, suffix: str
) -> None:
    again = read_kb(write_kb(thesis_kb, tmp_path / f"kb{suffix}"))
    assert again.equals(thesis_kb)
    for name in ("labels_", "confidence_", "masses_", "lower_", "upper_", "episodes_needed_"):
        np.testing.assert_array_equal(getattr(again, name), getattr(thesis_kb, name))
    assert again.actions == thesis_kb.actions and again.objects == thesis_kb.objects


def test_stored_numbers_are_exact(thesis_kb: KnowledgeBase, tmp_path: Path) -> None:
    graph = Graph().parse(write_kb(thesis_kb, tmp_path / "kb.ttl"))
    node = URIRef(KB + "Involvement_LightTheCandle_Jar")
    i, j = thesis_kb.action_index("light the candle"), thesis_kb.object_index("jar")
    assert graph.value(node, SEMKG.confidence).toPython() == thesis_kb.confidence_[i, j]
    assert graph.value(node, SEMKG.credibleUpper).toPython() == thesis_kb.upper_[i, j]


def test_custom_base_and_bad_base(thesis_kb: KnowledgeBase, tmp_path: Path) -> None:
    path = write_kb(thesis_kb, tmp_path / "kb.ttl", base="https://example.org/lab#")
    assert "@prefix kb: <https://example.org/lab#>" in path.read_text()
    assert "kb:CutTheApple" in path.read_text()
    assert read_kb(path).equals(thesis_kb)
    with pytest.raises(ParameterError, match="base"):
        write_kb(thesis_kb, tmp_path / "x.ttl", base="not an iri")
    assert not (tmp_path / "x.ttl").exists()


def test_writing_is_atomic(
    thesis_kb: KnowledgeBase, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import semkg.rdf._writer

    def broken(*args: object, **kwargs: object):  # type: ignore[no-untyped-def]
        yield "<a:b> <a:c> <a:d> ."
        raise RuntimeError("disk full")

    # N-Triples are written from the two parts of the lines, other formats from them all.
    real_parts = semkg.rdf._writer._line_parts
    monkeypatch.setattr(
        semkg.rdf._writer,
        "_line_parts",
        lambda *args: real_parts(*args)._replace(pairs=broken()),
    )
    monkeypatch.setattr(semkg.rdf._writer, "kb_ntriples", broken)
    for name in ("kb.nt", "kb.ttl"):
        target = tmp_path / name
        target.write_text("previous content")
        with pytest.raises(RuntimeError):
            write_kb(thesis_kb, target)
        assert target.read_text() == "previous content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kb.nt", "kb.ttl"]


def test_unreadable_rdf_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.ttl"
    bad.write_text("this is not turtle")
    with pytest.raises(RDFFormatError, match="bad.ttl: cannot parse"):
        read_kb(bad)
    empty = tmp_path / "empty.ttl"
    empty.write_text("")
    with pytest.raises(RDFFormatError, match="KnowledgeBaseBuild"):
        read_kb(empty)
    with pytest.raises(RDFFormatError, match="no such file"):
        read_kb(tmp_path / "absent.ttl")


def test_incomplete_involvement_node_is_named(thesis_kb: KnowledgeBase, tmp_path: Path) -> None:
    graph = kb_to_graph(thesis_kb)
    node = URIRef(KB + "Involvement_CutTheApple_Board")
    graph.remove((node, SEMKG.episodes, None))
    path = tmp_path / "broken.ttl"
    path.write_text(graph.serialize(format="turtle"))
    with pytest.raises(RDFFormatError, match="Involvement_CutTheApple_Board"):
        read_kb(path)


def _slicing() -> EpisodeSet:
    """Bread sliced with the knife or the butter knife, never a spoon."""
    rows = [
        ("slice", f"p{e % 3}", "s1", {"knife" if e % 2 else "butter knife": "110", "bread": "110"})
        for e in range(12)
    ]
    return make_episodes(rows, ["knife", "butter knife", "bread"])


#: Names a spoon, a class of its own and a parent of the tool that no episode observes.
_TAXONOMY = Taxonomy(
    {
        "knife": ("cutting tool",),
        "butter knife": ("cutting tool", "cutlery"),
        "spoon": ("cutlery",),
        "ladle": ("spoon",),
    }
)


@pytest.mark.parametrize("suffix", [".ttl", ".nt", ".jsonld", ".rdf"])
def test_a_taxonomy_naming_unobserved_classes_round_trips(tmp_path: Path, suffix: str) -> None:
    episodes = _slicing()
    kb = KnowledgeBase(taxonomy=_TAXONOMY).fit(episodes)
    assert "spoon" not in kb.objects and "cutlery" in kb.objects
    back = read_kb(write_kb(kb, tmp_path / f"kb{suffix}"))
    assert back.equals(kb)
    assert back.taxonomy_ is not None
    assert sorted(back.taxonomy_.links()) == sorted(_TAXONOMY.links())
    # The parameters alone give the same KB again from the episodes.
    refit = KnowledgeBase(**back.get_params()).fit(episodes)
    assert refit.objects == kb.objects
    assert refit.equals(kb)
    np.testing.assert_array_equal(refit.labels_, kb.labels_)


def test_unobserved_taxonomy_classes_are_labelled_classes_not_objects() -> None:
    graph = kb_to_graph(KnowledgeBase(taxonomy=_TAXONOMY).fit(_slicing()))
    spoon, ladle, cutlery = (URIRef(KB + name) for name in ("Spoon", "Ladle", "Cutlery"))
    assert (spoon, RDF.type, OWL.Class) in graph
    assert (spoon, RDFS.label, Literal("spoon", lang="en")) in graph
    assert (ladle, RDFS.subClassOf, spoon) in graph and (spoon, RDFS.subClassOf, cutlery) in graph
    assert (spoon, RDFS.subClassOf, SEMKG.Object) not in graph
    assert not list(graph.subjects(SEMKG.object, spoon))


def test_reading_builds_the_kb_from_its_parameters(tmp_path: Path) -> None:
    pseudo = {("slice", "bread"): (3.0, 1.0)}
    kb = KnowledgeBase(prior="jeffreys", pseudo_counts=pseudo, taxonomy=_TAXONOMY).fit(_slicing())
    params = read_kb(write_kb(kb, tmp_path / "kb.ttl")).get_params()
    assert params["pseudo_counts"] == pseudo
    assert isinstance(params["taxonomy"], Taxonomy)
    assert params["prior"] == "0.5,0.5" and params["rule"] == "bayes"


def test_role_hints_of_another_kb_are_refused(thesis_kb: KnowledgeBase) -> None:
    from semkg.roles import role_hints

    other = KnowledgeBase().fit(_slicing())
    with pytest.raises(ParameterError, match="another KB"):
        kb_ntriples(thesis_kb, roles=role_hints(other))


def test_writing_streams(tmp_path: Path) -> None:
    """Python memory while writing stays well below the file's size: lines are
    formatted one action at a time and streamed, never joined (what remains
    is per-pair arrays such as the role hints, ~200 bytes a pair against
    ~1,200 bytes of Turtle; Oxigraph's own buffers are not Python
    allocations, so they are not counted here)."""
    import tracemalloc

    rng = np.random.default_rng(3)
    n = rng.integers(20, 40, size=(40, 250))
    k = rng.binomial(n, 0.3)
    table = CountTable(
        tuple(f"action {i}" for i in range(40)), tuple(f"object {j}" for j in range(250)),
        n, k, k, rng.binomial(k, 0.5), k,
    )  # fmt: skip
    kb = KnowledgeBase(prior="uniform").fit(table)
    # The episodes to decide are the fit's numbers, computed when first read: not the writer's.
    assert kb.episodes_needed_.shape == table.shape
    for suffix in (".nt", ".ttl"):
        tracemalloc.start()
        try:
            path = write_kb(kb, tmp_path / f"kb{suffix}")
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        size = path.stat().st_size
        assert size > 5_000_000
        assert peak < size / 3, (suffix, peak, size)
    assert read_kb(tmp_path / "kb.ttl").equals(kb)


NAMES = st.text(alphabet="abcdefghij XYZ_-é\"'", min_size=1, max_size=12).filter(
    lambda s: s.strip() != ""
)


@st.composite
def count_tables(draw: st.DrawFn) -> CountTable:
    actions = draw(st.lists(NAMES, min_size=1, max_size=4, unique=True))
    objects = draw(st.lists(NAMES, min_size=1, max_size=5, unique=True))
    shape = (len(actions), len(objects))
    cells = draw(
        st.lists(
            st.tuples(
                st.integers(0, 40),
                st.integers(0, 40),
                st.integers(0, 40),
                st.integers(0, 40),
                st.integers(0, 40),
            ),
            min_size=shape[0] * shape[1],
            max_size=shape[0] * shape[1],
        )
    )
    n = np.array([c[0] for c in cells]).reshape(shape)
    k = np.array([[min(c[i], c[0]) for i in (1, 2, 3)] for c in cells]).reshape(shape + (3,))
    involved = np.minimum(
        np.maximum(k.max(axis=-1), np.array([c[4] for c in cells]).reshape(shape)),
        np.minimum(n, k.sum(axis=-1)),
    )
    return CountTable(tuple(actions), tuple(objects), n, k[..., 0], k[..., 1], k[..., 2], involved)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    table=count_tables(),
    rule=st.sampled_from(["bayes", "thesis"]),
    prior=st.sampled_from(["uniform", "jeffreys", "2.5,0.7"]),
    suffix=st.sampled_from([".ttl", ".nt", ".jsonld", ".rdf"]),
    pseudo=st.floats(0.0, 5.0),
)
def test_round_trips_are_exact_on_random_kbs(
    tmp_path: Path, table: CountTable, rule: str, prior: str, suffix: str, pseudo: float
) -> None:
    kb = KnowledgeBase(
        rule=rule,
        prior=prior,
        decisive=0.7,
        pseudo_counts={(table.actions[0], table.objects[0]): (pseudo, 1.0)},
    ).fit(table)
    again = read_kb(write_kb(kb, tmp_path / f"kb{suffix}"))
    assert again.equals(kb)
    assert again.actions == kb.actions and again.objects == kb.objects
    for name in ("labels_", "confidence_", "mean_", "undecided_"):
        np.testing.assert_array_equal(getattr(again, name), getattr(kb, name))
