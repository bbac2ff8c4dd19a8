"""The shipped ontology files: headers, declarations, axioms of docs/design.md."""

from __future__ import annotations

import pytest
from rdflib import Graph, Literal, URIRef
from rdflib.namespace import OWL, RDF, RDFS, XSD

from semkg.namespace import SEMKG
from semkg.resources import ontology_dir, ontology_file

FILES = ("semkg.ttl", "shapes.ttl", "align-dul.ttl", "dul-minimal.ttl")
DUL = "http://www.ontologydesignpatterns.org/ont/dul/DUL.owl#"


def _load(name: str) -> Graph:
    graph = Graph(bind_namespaces="none")
    graph.parse(ontology_file(name), format="turtle")
    return graph


@pytest.fixture(scope="module")
def tbox() -> Graph:
    return _load("semkg.ttl")


@pytest.mark.parametrize("name", FILES)
def test_file_has_ontology_header_with_version(name: str) -> None:
    graph = _load(name)
    headers = list(graph.subjects(RDF.type, OWL.Ontology))
    assert len(headers) == 1
    assert graph.value(headers[0], OWL.versionInfo) is not None
    assert graph.value(headers[0], RDFS.label) is not None


def test_ontology_folder_is_found() -> None:
    assert {p.name for p in ontology_dir().glob("*.ttl")} >= set(FILES)


NUMERIC = [
    "confidence", "alpha", "beta", "pseudoAlpha", "pseudoBeta", "posteriorMean", "logMean",
    "logOneMinusMean", "credibleLower", "credibleUpper", "probabilityRequired",
    "probabilityOptional", "probabilityNotRequired", "episodes", "involvedEpisodes",
    "graspedEpisodes", "movedEpisodes", "stateChangedEpisodes", "episodesToDecide",
    "requiredThreshold", "notRequiredThreshold", "decisiveness", "credibleLevel", "priorAlpha",
    "priorBeta", "episodeCount",
]  # fmt: skip


@pytest.mark.parametrize("name", NUMERIC)
def test_numeric_properties_are_functional_datatype_properties(tbox: Graph, name: str) -> None:
    term = SEMKG[name]
    assert (term, RDF.type, OWL.DatatypeProperty) in tbox
    assert (term, RDF.type, OWL.FunctionalProperty) in tbox
    assert tbox.value(term, RDFS.domain) is not None
    assert tbox.value(term, RDFS.range) in {XSD.double, XSD.nonNegativeInteger}


@pytest.mark.parametrize("name", ["action", "object", "position"])
def test_structure_properties_are_annotation_properties(tbox: Graph, name: str) -> None:
    assert (SEMKG[name], RDF.type, OWL.AnnotationProperty) in tbox


@pytest.mark.parametrize("name", ["level", "roleHint", "concernsAction", "concernsObject"])
def test_what_reasoners_must_see_are_object_properties(tbox: Graph, name: str) -> None:
    # Values are named individuals (levels, role hints) or the export's class assertions.
    assert (SEMKG[name], RDF.type, OWL.ObjectProperty) in tbox
    assert (SEMKG[name], RDF.type, OWL.AnnotationProperty) not in tbox


def test_every_object_and_datatype_property_has_domain_and_range(tbox: Graph) -> None:
    for kind in (OWL.ObjectProperty, OWL.DatatypeProperty):
        for prop in tbox.subjects(RDF.type, kind):
            if str(prop).startswith(str(SEMKG._NS)):
                assert tbox.value(prop, RDFS.domain) is not None, prop
                assert tbox.value(prop, RDFS.range) is not None, prop


def test_requires_object_is_under_involves_object(tbox: Graph) -> None:
    assert (SEMKG.requiresObject, RDFS.subPropertyOf, SEMKG.involvesObject) in tbox
    assert (SEMKG.requiresObject, RDF.type, OWL.ObjectProperty) in tbox


@pytest.mark.parametrize("level", ["Required", "Optional", "NotRequired"])
def test_levels_are_individuals(tbox: Graph, level: str) -> None:
    assert (SEMKG[level], RDF.type, SEMKG.InvolvementLevel) in tbox
    assert (SEMKG[level], RDF.type, OWL.NamedIndividual) in tbox


def test_classes_are_declared(tbox: Graph) -> None:
    for name in ("Action", "Object", "Involvement", "InvolvementLevel", "KnowledgeBaseBuild"):
        assert (SEMKG[name], RDF.type, OWL.Class) in tbox


def test_alignment_declares_but_does_not_import() -> None:
    graph = _load("align-dul.ttl")
    assert not list(graph.objects(None, OWL.imports))
    assert (SEMKG.Action, RDFS.subClassOf, URIRef(DUL + "Action")) in graph
    assert (SEMKG.Object, RDFS.subClassOf, URIRef(DUL + "PhysicalObject")) in graph
    assert (SEMKG.involvesObject, RDFS.subPropertyOf, URIRef(DUL + "hasParticipant")) in graph
    # Kept as annotations: as axioms they put KB individuals under DUL's
    # Situation / Role, where Pellet does not finish (benchmarks/bench_reasoners.py).
    assert (SEMKG.Involvement, RDFS.subClassOf, URIRef(DUL + "Situation")) not in graph
    assert (SEMKG.Involvement, RDFS.seeAlso, URIRef(DUL + "Situation")) in graph
    assert not [t for t in graph.subjects(RDF.type, None) if str(t).startswith(str(SEMKG._NS))]
    used = {o for o in graph.objects() if isinstance(o, URIRef) and str(o).startswith(DUL)}
    for term in used:
        assert graph.value(term, RDF.type) is not None, f"{term} used but not declared"


def test_action_is_never_under_a_task() -> None:
    graph = _load("align-dul.ttl") + _load("semkg.ttl")
    supers = set(graph.transitive_objects(SEMKG.Action, RDFS.subClassOf))
    assert not any("Task" in str(s) for s in supers)


def test_local_dul_excerpt_says_what_it_is() -> None:
    graph = _load("dul-minimal.ttl")
    header = next(graph.subjects(RDF.type, OWL.Ontology))
    assert "minimal" in str(graph.value(header, RDFS.label))
    assert (URIRef(DUL + "Event"), OWL.disjointWith, URIRef(DUL + "Object")) in graph


def test_version_matches_package() -> None:
    import semkg

    graph = _load("semkg.ttl")
    header = next(graph.subjects(RDF.type, OWL.Ontology))
    assert graph.value(header, OWL.versionInfo) == Literal(semkg.__version__)
