"""The SEMKG namespace class and ontology/semkg.ttl declare the same terms."""

from __future__ import annotations

import pytest
from rdflib import Graph, URIRef
from rdflib.namespace import OWL, RDF, RDFS

from semkg.namespace import SEMKG, SEMKG_IRI
from semkg.resources import ontology_file

_DECLARATIONS = {
    OWL.Class,
    OWL.NamedIndividual,
    OWL.ObjectProperty,
    OWL.DatatypeProperty,
    OWL.AnnotationProperty,
}


@pytest.fixture(scope="module")
def tbox() -> Graph:
    graph = Graph(bind_namespaces="none")
    graph.parse(ontology_file("semkg.ttl"), format="turtle")
    return graph


def _python_terms() -> set[URIRef]:
    return {URIRef(SEMKG_IRI + name) for name in SEMKG.__annotations__}


def _turtle_terms(graph: Graph) -> set[URIRef]:
    return {
        s
        for s, o in graph.subject_objects(RDF.type)
        if isinstance(s, URIRef) and str(s).startswith(SEMKG_IRI) and o in _DECLARATIONS
    }


def test_every_python_term_is_declared_in_the_turtle(tbox: Graph) -> None:
    missing = _python_terms() - _turtle_terms(tbox)
    assert not missing, f"in semkg/namespace.py but not declared in semkg.ttl: {sorted(missing)}"


def test_every_turtle_term_is_in_the_python_namespace(tbox: Graph) -> None:
    extra = _turtle_terms(tbox) - _python_terms()
    assert not extra, f"declared in semkg.ttl but missing from semkg/namespace.py: {sorted(extra)}"


def test_no_semkg_iri_is_used_without_declaration(tbox: Graph) -> None:
    used = {
        node
        for triple in tbox
        for node in triple
        if isinstance(node, URIRef) and str(node).startswith(SEMKG_IRI)
    }
    assert used <= _python_terms()


def test_namespace_refuses_typos() -> None:
    with pytest.raises(AttributeError):
        SEMKG.requiresObjekt  # noqa: B018


@pytest.mark.parametrize("name", sorted(SEMKG.__annotations__))
def test_term_has_label_and_comment(tbox: Graph, name: str) -> None:
    term = URIRef(SEMKG_IRI + name)
    assert tbox.value(term, RDFS.label) is not None
    assert tbox.value(term, RDFS.comment) is not None
