"""Exports: OWL for DL reasoners (HermiT via owlready2), ProbLog, RDF formats."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from rdflib import Graph, URIRef
from rdflib.namespace import OWL, RDF, RDFS

from semkg.cli import main
from semkg.data import thesis_episodes
from semkg.errors import ParameterError
from semkg.export import export_kb, problog_atoms, problog_program, write_owl
from semkg.kb import KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE, SEMKG
from semkg.rdf import read_kb, write_kb

from .owl_world import load_ontology

KB = DEFAULT_KB_BASE


@pytest.mark.parametrize("align", [False, True])
def test_owl_export_is_one_ontology_with_tbox_and_axioms(
    thesis_kb: KnowledgeBase, tmp_path: Path, align: bool
) -> None:
    graph = Graph(bind_namespaces="none")
    graph.parse(write_owl(thesis_kb, tmp_path / "kb.owl", align=align), format="xml")
    assert list(graph.subjects(RDF.type, OWL.Ontology)) == [URIRef(KB.rstrip("/"))]
    assert (SEMKG.requiresObject, RDFS.subPropertyOf, SEMKG.involvesObject) in graph
    assert (SEMKG.alpha, RDF.type, OWL.FunctionalProperty) in graph
    fillers = {
        graph.value(r, OWL.someValuesFrom)
        for r in graph.objects(URIRef(KB + "CutTheApple"), RDFS.subClassOf)
        if (r, OWL.onProperty, SEMKG.requiresObject) in graph
    }
    # With align, role-typed fillers (Knife and isClassifiedBy some Instrument) come on top.
    assert {f for f in fillers if isinstance(f, URIRef)} == {
        URIRef(KB + "Knife"),
        URIRef(KB + "Apple"),
    }
    soma_knife = URIRef("http://www.ease-crc.org/ont/SOMA.owl#Knife")
    assert ((URIRef(KB + "Knife"), RDFS.subClassOf, soma_knife) in graph) is align


@pytest.mark.skipif(
    shutil.which("java") is None, reason="HermiT needs Java, and no 'java' is on PATH"
)
@pytest.mark.parametrize("align", [False, True])
def test_hermit_finds_the_export_consistent_and_classifies_a_query_class(
    thesis_kb: KnowledgeBase, tmp_path: Path, align: bool
) -> None:
    owlready2, world, onto = load_ontology(write_owl(thesis_kb, tmp_path / "kb.owl", align=align))
    kb = onto.get_namespace(KB)
    semkg = onto.get_namespace(str(SEMKG._NS))
    with onto:
        query = owlready2.types.new_class("ActionsRequiringKnifeAndApple", (owlready2.Thing,))
        query.equivalent_to = [
            semkg.Action & semkg.requiresObject.some(kb.Knife) & semkg.requiresObject.some(kb.Apple)
        ]
        pen_paper = owlready2.types.new_class("ActionsRequiringPen", (owlready2.Thing,))
        pen_paper.equivalent_to = [semkg.Action & semkg.requiresObject.some(kb.Pen)]
    # Raises OwlReadyInconsistentOntologyError if the export is inconsistent.
    owlready2.sync_reasoner_hermit(world, infer_property_values=False, debug=0)
    assert list(world.inconsistent_classes()) == []
    assert kb.CutTheApple in query.descendants()
    assert set(query.descendants()) == {query, kb.CutTheApple}
    assert kb.WriteSomethingDown in pen_paper.descendants()
    assert kb.CutTheApple not in pen_paper.descendants()


def _evaluate(program: str) -> dict[str, float]:
    pytest.importorskip("problog", reason="problog is missing (extra 'reasoners')")
    from problog import get_evaluatable
    from problog.program import PrologString

    result = get_evaluatable().create_from(PrologString(program)).evaluate()
    return {str(term): float(p) for term, p in result.items()}


@pytest.mark.parametrize(
    ("objects", "closed"),
    [(["pen", "paper"], False), (["knife"], False), (["glass", "jar"], True), (["TV"], True)],
)
@pytest.mark.parametrize("action_prior", ["uniform", "episodes"])
def test_problog_actions_for_objects_equal_the_api(
    objects: list[str], closed: bool, action_prior: str
) -> None:
    kb = KnowledgeBase(action_prior=action_prior).fit(thesis_episodes())
    atoms = dict(zip(kb.objects, problog_atoms(kb.objects), strict=False))
    actions = dict(zip(kb.actions, problog_atoms(kb.actions), strict=False))
    world = "closed" if closed else "open"
    evidence = [f"evidence(observed_{world}({atoms[o]}))." for o in objects]
    if closed:
        evidence += [
            f"evidence(untouched_closed({atoms[o]}))." for o in kb.objects if o not in objects
        ]
        evidence.append(f"evidence(sized_closed({len(set(objects))})).")
    query = f"\nquery(recognise_{world}(A)).\n"
    answer = _evaluate(problog_program(kb) + "\n".join(evidence) + query)
    for score in kb.actions_for(objects, closed_world=closed).actions:
        # ProbLog's knowledge compilation sums in another order: a few 1e-9 relative.
        assert answer[f"recognise_{world}({actions[score.action]})"] == pytest.approx(
            score.probability, rel=1e-8, abs=1e-12
        )


def test_problog_untempered_model_is_the_generative_one() -> None:
    kb = KnowledgeBase(prior="uniform").fit(thesis_episodes())
    atoms = dict(zip(kb.objects, problog_atoms(kb.objects), strict=False))
    actions = dict(zip(kb.actions, problog_atoms(kb.actions), strict=False))
    answer = _evaluate(
        problog_program(kb) + f"evidence(observed({atoms['pen']})).\nquery(action(A)).\n"
    )
    j = kb.object_index("pen")
    score = kb.action_log_prior_ + np.log(kb.involvement_probability_[:, j])
    expected = np.exp(score - np.logaddexp.reduce(score))
    for i, action in enumerate(kb.actions):
        assert answer[f"action({actions[action]})"] == pytest.approx(expected[i], rel=1e-9)


def test_problog_objects_for_action_equal_the_api(thesis_kb: KnowledgeBase) -> None:
    answer = _evaluate(
        problog_program(thesis_kb) + "query(requires(cut_the_apple, O)).\n"
        "query(required_object(cut_the_apple, O)).\n"
    )
    atoms = dict(zip(thesis_kb.objects, problog_atoms(thesis_kb.objects), strict=False))
    for obj in thesis_kb.objects_for("cut the apple").objects:
        assert answer[f"requires(cut_the_apple,{atoms[obj.object]})"] == pytest.approx(
            obj.mean, rel=1e-12
        )
    required = {k for k, p in answer.items() if k.startswith("required_object") and p == 1.0}
    assert required == {
        "required_object(cut_the_apple,knife)",
        "required_object(cut_the_apple,apple)",
    }


def test_problog_program_text(thesis_kb: KnowledgeBase) -> None:
    program = problog_program(thesis_kb)
    assert "0.96875::requires(cut_the_apple, knife)." in program
    assert "name(turn_on_the_tv, 'turn on the TV')." in program
    assert "level(cut_the_apple, knife, required)." in program


@pytest.mark.parametrize(
    ("target", "suffix"), [("ttl", ".ttl"), ("nt", ".nt"), ("jsonld", ".jsonld"), ("xml", ".rdf")]
)
def test_rdf_exports_read_back_equal(
    thesis_kb: KnowledgeBase, tmp_path: Path, target: str, suffix: str
) -> None:
    path = export_kb(thesis_kb, tmp_path / f"kb{suffix}", to=target)
    assert read_kb(path).equals(thesis_kb)


def test_unknown_target_is_refused(thesis_kb: KnowledgeBase, tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="unknown export target 'graphml2'"):
        export_kb(thesis_kb, tmp_path / "x", to="graphml2")


def test_cli_export(thesis_kb: KnowledgeBase, tmp_path: Path) -> None:
    kb = write_kb(thesis_kb, tmp_path / "kb.jsonld")
    for target, name in [
        ("owl", "kb.owl"),
        ("problog", "kb.pl"),
        ("nt", "kb.nt"),
        ("ttl", "kb.ttl"),
        ("graphml", "kb.graphml"),
    ]:
        assert main(["export", str(kb), "--to", target, "-o", str(tmp_path / name)]) == 0
    assert "::requires(" in (tmp_path / "kb.pl").read_text(encoding="utf-8")
    assert read_kb(tmp_path / "kb.nt").equals(thesis_kb)
    assert "<graphml" in (tmp_path / "kb.graphml").read_text(encoding="utf-8")
    assert (
        main(["export", str(tmp_path / "absent.ttl"), "--to", "owl", "-o", str(tmp_path / "y.owl")])
        == 1
    )
    with pytest.raises(SystemExit):
        main(["export", str(kb), "--to", "pdf", "-o", str(tmp_path / "z")])
