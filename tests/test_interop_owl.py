"""The OWL export for KnowRob, Protégé, HermiT and Pellet (with the real SOMA/DUL when present)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from rdflib import BNode, Graph, Literal, URIRef
from rdflib.compare import isomorphic
from rdflib.namespace import OWL, RDF, RDFS, XSD

from semkg.alignment import DUL, SOMA, load_links, normalise_name, soma_links
from semkg.errors import ParameterError
from semkg.kb import KnowledgeBase
from semkg.namespace import DEFAULT_KB_BASE, SEMKG
from semkg.owl import CATALOG_NAME, SOMA_FILES, owl_triples, write_owl
from semkg.resources import ontology_dir
from semkg.roles import Role, role_hints

from .owl_world import load_ontology

KB = DEFAULT_KB_BASE
REFS = Path(__file__).resolve().parents[2] / "shared" / "ontology-refs" / "soma"
needs_refs = pytest.mark.skipif(
    not (REFS / "DUL.owl").is_file(),
    reason=f"the reference SOMA/DUL ontologies are not at {REFS}",
)
needs_java = pytest.mark.skipif(
    shutil.which("java") is None, reason="HermiT and Pellet need Java, and no 'java' is on PATH"
)
SOMA_KINDS = {"object": DUL + "PhysicalObject", "task": DUL + "Task", "role": DUL + "Role"}


@pytest.fixture(scope="module")
def soma_graph() -> Graph:
    if not (REFS / "DUL.owl").is_file():
        pytest.skip(f"the reference SOMA/DUL ontologies are not at {REFS}")
    graph = Graph(bind_namespaces="none")
    for file in sorted(REFS.glob("*.owl")):
        graph.parse(file, format="xml")
    return graph


@pytest.fixture
def aligned_owl(thesis_kb: KnowledgeBase, tmp_path: Path) -> Path:
    """The thesis KB as OWL aligned to DUL and SOMA, for the reasoners (extra 'reasoners')."""
    pytest.importorskip("owlready2", reason="owlready2 is missing (extra 'reasoners')")
    return write_owl(thesis_kb, tmp_path / "kb.owl", align=True)


def _export(kb: KnowledgeBase, tmp_path: Path, **options: object) -> Graph:
    graph = Graph(bind_namespaces="none")
    graph.parse(write_owl(kb, tmp_path / "kb.owl", **options), format="xml")  # type: ignore[arg-type]
    return graph


def _fillers(graph: Graph, cls: URIRef, prop: URIRef, kind: URIRef = OWL.someValuesFrom) -> set:
    return {
        graph.value(r, kind)
        for r in graph.objects(cls, RDFS.subClassOf)
        if (r, OWL.onProperty, prop) in graph
    }


# ---------------------------------------------------------------- point 2: SOMA links


@needs_refs
def test_every_linked_iri_exists_in_soma_with_its_kind(soma_graph: Graph) -> None:
    links = soma_links()
    assert links.all_iris(), "the links file is empty"
    for iri, kind in links.all_iris().items():
        term = URIRef(iri)
        assert (term, RDF.type, OWL.Class) in soma_graph, f"{iri} is not a class of SOMA"
        ancestors = set(soma_graph.transitive_objects(term, RDFS.subClassOf))
        assert URIRef(SOMA_KINDS[kind]) in ancestors, f"{iri} is not under {SOMA_KINDS[kind]}"


@needs_refs
def test_every_dul_and_soma_term_of_the_alignment_exists_with_its_kind(soma_graph: Graph) -> None:
    align = Graph(bind_namespaces="none").parse(ontology_dir() / "align-dul.ttl")
    external = {s for s in align.subjects(RDF.type, None) if str(s).startswith((DUL, SOMA))}
    assert URIRef(DUL + "executesTask") in external
    for term in external:
        for kind in align.objects(term, RDF.type):
            assert (term, RDF.type, kind) in soma_graph, f"{term} is not a {kind} in SOMA/DUL"


def test_links_match_names_loosely_and_leave_unknown_names_alone() -> None:
    links = soma_links()
    assert links.object_class("Glass") == SOMA + "Glass"
    assert links.object_class("jar") == SOMA + "Jar"
    assert links.object_class("candle") is None
    assert links.task("Cut the apple") == SOMA + "Cutting"
    assert links.task("refill_the_glass") == SOMA + "PouringInto"
    assert links.task("write something down") is None
    assert links.role("incidental") == SOMA + "Obstacle"
    assert links.role("device") is None
    assert normalise_name("KitchenKnife") == "kitchen knife"


def test_a_bad_links_file_is_refused_with_its_name(tmp_path: Path) -> None:
    bad = tmp_path / "links.toml"
    bad.write_text('[objects]\nknife = "Kn ife"\n', encoding="utf-8")
    with pytest.raises(ParameterError, match=r"links.toml: \[objects\] knife = 'Kn ife'"):
        load_links(bad)
    bad.write_text("[objects\n", encoding="utf-8")
    with pytest.raises(ParameterError, match="links.toml: cannot read"):
        load_links(bad)


def test_aligned_export_links_objects_tasks_and_roles(
    thesis_kb: KnowledgeBase, tmp_path: Path
) -> None:
    graph = _export(thesis_kb, tmp_path, align=True)
    for name in ("Knife", "Glass", "Jar"):
        assert (URIRef(KB + name), RDFS.subClassOf, URIRef(SOMA + name)) in graph
    assert not [
        o for o in graph.objects(URIRef(KB + "Candle"), RDFS.subClassOf) if str(o).startswith(SOMA)
    ]
    executes = URIRef(DUL + "executesTask")
    assert _fillers(graph, URIRef(KB + "CutTheApple"), executes) == {URIRef(SOMA + "Cutting")}
    assert _fillers(graph, URIRef(KB + "RefillTheGlass"), executes) == {
        URIRef(SOMA + "PouringInto")
    }
    assert _fillers(graph, URIRef(KB + "LightTheCandle"), executes) == set()
    # The knife in cutting is an instrument (role hint) of a required pair.
    assert role_hints(thesis_kb).role("cut the apple", "knife") is Role.INSTRUMENT
    roles = set()
    for filler in _fillers(graph, URIRef(KB + "CutTheApple"), SEMKG.requiresObject):
        members = graph.value(filler, OWL.intersectionOf)
        if members is None:
            continue
        items = list(graph.items(members))
        restriction = next(i for i in items if isinstance(i, BNode))
        assert graph.value(restriction, OWL.onProperty) == URIRef(DUL + "isClassifiedBy")
        roles.add(
            (
                next(i for i in items if isinstance(i, URIRef)),
                graph.value(restriction, OWL.someValuesFrom),
            )
        )
    assert (URIRef(KB + "Knife"), URIRef(SOMA + "Instrument")) in roles


# ---------------------------------------------------------------- point 3: what reasoners see


def test_involvement_nodes_are_visible_to_reasoners(
    thesis_kb: KnowledgeBase, tmp_path: Path
) -> None:
    graph = _export(thesis_kb, tmp_path)
    assert (SEMKG.level, RDF.type, OWL.ObjectProperty) in graph
    assert (SEMKG.roleHint, RDF.type, OWL.ObjectProperty) in graph
    assert (SEMKG.level, RDF.type, OWL.AnnotationProperty) not in graph
    node = URIRef(KB + "Involvement_CutTheApple_Knife")
    assert (node, SEMKG.level, SEMKG.Required) in graph
    assert (node, SEMKG.roleHint, SEMKG.Instrument) in graph
    typed = {
        (graph.value(t, OWL.onProperty), graph.value(t, OWL.allValuesFrom))
        for t in graph.objects(node, RDF.type)
        if isinstance(t, BNode)
    }
    assert typed == {
        (SEMKG.concernsAction, URIRef(KB + "CutTheApple")),
        (SEMKG.concernsObject, URIRef(KB + "Knife")),
    }
    # The existing contract stays: annotation links and numbers on the node.
    assert (node, SEMKG.action, URIRef(KB + "CutTheApple")) in graph
    assert (node, SEMKG.confidence, None) in graph


def test_required_axioms_carry_their_posterior_probability(
    thesis_kb: KnowledgeBase, tmp_path: Path
) -> None:
    graph = _export(thesis_kb, tmp_path)
    annotated = {}
    for axiom in graph.subjects(RDF.type, OWL.Axiom):
        target = graph.value(axiom, OWL.annotatedTarget)
        if graph.value(target, OWL.onProperty) == SEMKG.requiresObject:
            key = (graph.value(axiom, OWL.annotatedSource), graph.value(target, OWL.someValuesFrom))
            annotated[key] = graph.value(axiom, SEMKG.posteriorProbability)
    i, j = thesis_kb.actions.index("write something down"), thesis_kb.objects.index("paper")
    paper = annotated[(URIRef(KB + "WriteSomethingDown"), URIRef(KB + "Paper"))]
    assert paper.datatype == XSD.double
    assert float(paper) == pytest.approx(float(thesis_kb.masses_[i, j, 0]), rel=1e-12)
    required = int((thesis_kb.labels_ == 0).sum())
    assert len(annotated) == required


def test_export_has_its_own_activity_and_keeps_the_build_time(tmp_path: Path) -> None:
    from semkg.cli import main
    from semkg.data import thesis_episodes
    from semkg.rdf import build_time, read_kb

    kb_file = tmp_path / "kb.ttl"
    assert (
        main(
            [
                "build",
                str(Path(__file__).resolve().parents[1] / "semkg/data/thesis_study.csv"),
                "-o",
                str(kb_file),
            ]
        )
        == 0
    )
    built = (
        Graph()
        .parse(kb_file)
        .value(URIRef(KB + "build"), URIRef("http://www.w3.org/ns/prov#endedAtTime"))
    )
    ended = URIRef("http://www.w3.org/ns/prov#endedAtTime")
    # Backdate the build so that an overwritten time could not pass unnoticed.
    old = kb_file.read_text(encoding="utf-8").replace(str(built), "2001-02-03T04:05:06+00:00")
    kb_file.write_text(old, encoding="utf-8")
    for target, name, fmt in [
        ("ttl", "again.ttl", "turtle"),
        ("owl", "kb.owl", "xml"),
        ("nt", "kb.nt", "nt"),
    ]:
        assert main(["export", str(kb_file), "--to", target, "-o", str(tmp_path / name)]) == 0
        graph = Graph().parse(tmp_path / name, format=fmt)
        assert graph.value(URIRef(KB + "build"), ended) == Literal(
            "2001-02-03T04:05:06+00:00", datatype=XSD.dateTime
        )
    owl = Graph().parse(tmp_path / "kb.owl", format="xml")
    export = URIRef(KB + "export")
    assert (export, URIRef("http://www.w3.org/ns/prov#used"), URIRef(KB + "knowledgeBase")) in owl
    assert str(owl.value(export, ended)) != "2001-02-03T04:05:06+00:00"
    kb = read_kb(kb_file)
    assert build_time(kb) == "2001-02-03T04:05:06+00:00"
    kb.partial_fit(thesis_episodes())
    assert build_time(kb) is None  # a KB learned further is a new build


# ------------------------------------------------------- point 4: imports, catalog, RDF/XML


def test_imports_replace_the_local_excerpt_and_write_a_catalog(
    thesis_kb: KnowledgeBase, tmp_path: Path
) -> None:
    graph = _export(thesis_kb, tmp_path, imports=["soma"])
    header = URIRef(KB.rstrip("/"))
    assert set(graph.objects(header, OWL.imports)) == {
        URIRef("http://www.ease-crc.org/ont/SOMA.owl")
    }
    assert (URIRef(DUL + "Event"), OWL.disjointWith, URIRef(DUL + "Object")) not in graph
    assert (URIRef(KB + "Knife"), RDFS.subClassOf, URIRef(SOMA + "Knife")) in graph
    catalog = (tmp_path / CATALOG_NAME).read_text(encoding="utf-8")
    assert 'name="http://www.ease-crc.org/ont/DUL.owl" uri="DUL.owl"' in catalog
    assert catalog.count("<uri ") == len(SOMA_FILES)
    with pytest.raises(ParameterError, match="unknown import 'cyc'"):
        owl_triples(thesis_kb, imports=["cyc"])
    with pytest.raises(ParameterError, match="no DUL.owl there"):
        write_owl(thesis_kb, tmp_path / "x.owl", imports=["dul"], ontology_dir=tmp_path)
    assert not (tmp_path / "x.owl").exists()


@needs_refs
def test_catalog_entries_point_at_the_local_copies(
    thesis_kb: KnowledgeBase, tmp_path: Path
) -> None:
    import xml.etree.ElementTree as ET

    out = tmp_path / "out"
    out.mkdir()
    write_owl(thesis_kb, out / "kb.owl", imports=["soma-home"], ontology_dir=REFS)
    entries = ET.parse(out / CATALOG_NAME).getroot()
    for entry in entries:
        file = (out / entry.get("uri", "")).resolve()
        assert file.is_file(), entry.attrib
        headers = {
            str(s) for s in Graph().parse(file, format="xml").subjects(RDF.type, OWL.Ontology)
        }
        assert entry.get("name") in headers or entry.get("name", "").endswith("SOMA-ALL.owl")


@pytest.mark.parametrize("name", ["semkg", "align-dul", "dul-minimal", "shapes", "soma-links"])
def test_every_ontology_file_is_offered_as_rdfxml_too(name: str) -> None:
    if name == "soma-links":
        assert not (ontology_dir() / "soma-links.owl").exists()  # TOML, not RDF
        return
    turtle = Graph().parse(ontology_dir() / f"{name}.ttl", format="turtle")
    xml = Graph().parse(ontology_dir() / f"{name}.owl", format="xml")
    assert isomorphic(turtle, xml), (
        f"ontology/{name}.owl is stale: run python tools/ontology_rdfxml.py"
    )


def test_owlready2_loads_the_rdfxml_alignment() -> None:
    _, _, onto = load_ontology(ontology_dir() / "align-dul.owl")
    semkg = onto.get_namespace(str(SEMKG._NS))
    dul = onto.get_namespace(DUL)
    assert dul.Action in semkg.Action.is_a


# ---------------------------------------------------------------- point 1: both reasoners, real DUL


@needs_refs
@needs_java
@pytest.mark.parametrize("reasoner", ["pellet", "hermit"])
def test_both_reasoners_find_the_export_consistent_with_real_dul(
    aligned_owl: Path, reasoner: str
) -> None:
    from semkg.reasoners import run_reasoner

    # Pellet needed 2-12 s here; before the redesign it never finished (see bench_reasoners).
    run = run_reasoner(reasoner, [REFS / "DUL.owl", aligned_owl], task="consistency", timeout=240)
    assert run.finished, f"{reasoner} did not finish in 240 s"
    assert run.consistent is True, run.output[-2000:]


@needs_refs
@needs_java
@pytest.mark.slow
def test_hermit_classifies_the_export_with_real_dul(aligned_owl: Path) -> None:
    from semkg.reasoners import run_reasoner

    # Times are in docs/benchmarks.md (bench_reasoners); the limit only stops a hung run.
    run = run_reasoner("hermit", [REFS / "DUL.owl", aligned_owl], task="classify", timeout=600)
    assert run.finished and run.consistent is True, run.output[-2000:]
    found = run.subsumptions()
    assert run.unsatisfiable() == set()
    assert (KB + "CutTheApple", DUL + "Action") in found
    assert (KB + "Knife", DUL + "PhysicalObject") in found
    assert (DUL + "Action", DUL + "Event") in found  # DUL's own hierarchy, classified too


@needs_refs
@needs_java
@pytest.mark.slow
def test_hermit_classifies_the_export_with_soma(aligned_owl: Path) -> None:
    from semkg.reasoners import run_reasoner

    files = [REFS / "DUL.owl", REFS / "SOMA.owl", aligned_owl]
    run = run_reasoner("hermit", files, task="classify", timeout=900)
    assert run.finished and run.consistent is True, run.output[-2000:]
    found = run.subsumptions()
    assert run.unsatisfiable() == set()
    assert (KB + "CutTheApple", DUL + "Event") in found
    assert (KB + "Glass", DUL + "PhysicalObject") in found
    assert (SOMA + "RecordedEpisode", DUL + "Situation") in found  # SOMA.owl's hierarchy


@needs_java
def test_pellet_classifies_the_export_with_the_local_dul_excerpt(aligned_owl: Path) -> None:
    # Pellet 2.3.1 classifies no ontology holding the real DUL (bench_reasoners shows why);
    # with the local excerpt it classifies the export's own axioms.
    from semkg.reasoners import run_reasoner

    run = run_reasoner("pellet", [aligned_owl], task="classify", timeout=600)
    assert run.finished and run.consistent is True, run.output[-2000:]
    assert run.unsatisfiable() == set()
    found = run.subsumptions()
    assert (KB + "CutTheApple", DUL + "Action") in found
    assert (KB + "Knife", SOMA + "Knife") in found


def test_subsumptions_are_read_from_either_reasoners_output() -> None:
    from semkg.reasoners import ReasonerRun

    hermit = (
        "SubClassOf( <urn:x#E> <urn:x#A> )\n"
        "EquivalentClasses( <urn:x#B> <urn:x#E> )\n"
        "EquivalentClasses( <http://www.w3.org/2002/07/owl#Nothing> <urn:x#C> )\n"
    )
    pellet = (
        "\n http://www.w3.org/2002/07/owl#Thing\n    urn:x#A\n       urn:x#B = urn:x#E\n"
        "    urn:x#D\n http://www.w3.org/2002/07/owl#Nothing = urn:x#C\n\n"
        "Classifiying 15 elements\nClassifiying:  6% complete in 00:00\n"
    )
    expected = {
        ("urn:x#B", "urn:x#A"),
        ("urn:x#E", "urn:x#A"),
        ("urn:x#B", "urn:x#E"),
        ("urn:x#E", "urn:x#B"),
        ("urn:x#C", str(OWL.Nothing)),
    }
    for name, output in [("hermit", hermit), ("pellet", pellet)]:
        run = ReasonerRun(name, "classify", 1.0, True, True, output)
        assert run.subsumptions() == expected, name
        assert run.unsatisfiable() == {"urn:x#C"}


@needs_java
def test_a_reasoner_reports_an_inconsistent_ontology(aligned_owl: Path, tmp_path: Path) -> None:
    from semkg.reasoners import run_reasoner

    # An action class that is also an object class: DUL makes events and objects disjoint.
    clash = tmp_path / "clash.ttl"
    clash.write_text(
        f"<{KB}Knife> a <{KB}CutTheApple> .\n"
        f"<{KB}Knife> <http://www.w3.org/2000/01/rdf-schema#subClassOf> <{SEMKG.Action}> .\n"
        f"<{KB}x> a <{KB}Knife> .\n",
        encoding="utf-8",
    )
    run = run_reasoner("hermit", [aligned_owl, clash], task="consistency", timeout=240)
    assert run.finished and run.consistent is False


# ---------------------------------------------------------------- the KnowRob question by task


def _cutting_query() -> str:
    return """
    PREFIX rdfs: <http://www.w3.org/2000/01/rdf-schema#>
    PREFIX owl: <http://www.w3.org/2002/07/owl#>
    PREFIX dul: <http://www.ontologydesignpatterns.org/ont/dul/DUL.owl#>
    PREFIX soma: <http://www.ease-crc.org/ont/SOMA.owl#>
    PREFIX semkg: <https://w3id.org/semkg/ontology#>
    SELECT DISTINCT ?objectLabel WHERE {
      ?action rdfs:subClassOf [ owl:onProperty dul:executesTask ; owl:someValuesFrom ?task ] .
      ?task rdfs:subClassOf* soma:Cutting .
      ?action rdfs:subClassOf [ owl:onProperty semkg:requiresObject ; owl:someValuesFrom ?object ] .
      ?object rdfs:subClassOf semkg:Object ; rdfs:label ?objectLabel .
    }"""


@needs_refs
def test_which_objects_are_required_for_a_cutting_task_from_the_export_and_soma(
    thesis_kb: KnowledgeBase, tmp_path: Path, soma_graph: Graph
) -> None:
    graph = _export(thesis_kb, tmp_path, imports=["soma-home"]) + soma_graph
    # Cutting itself is linked; a SOMA subtask of it must not match other actions.
    rows = {str(r.objectLabel) for r in graph.query(_cutting_query())}
    assert rows == {"knife", "apple"}


@needs_java
def test_hermit_answers_the_cutting_question_as_a_dl_query(
    thesis_kb: KnowledgeBase, tmp_path: Path
) -> None:
    owlready2, world, onto = load_ontology(write_owl(thesis_kb, tmp_path / "kb.owl", align=True))
    kb = onto.get_namespace(KB)
    dul = onto.get_namespace(DUL)
    soma = onto.get_namespace(SOMA)
    semkg = onto.get_namespace(str(SEMKG._NS))
    with onto:
        cutting = owlready2.types.new_class("CuttingActions", (owlready2.Thing,))
        cutting.equivalent_to = [semkg.Action & dul.executesTask.some(soma.Cutting)]
        instrumented = owlready2.types.new_class("NeedsAnInstrument", (owlready2.Thing,))
        instrumented.equivalent_to = [
            semkg.Action & semkg.requiresObject.some(dul.isClassifiedBy.some(soma.Instrument))
        ]
        about_cutting = owlready2.types.new_class("AboutCutting", (owlready2.Thing,))
        # Involvement, or the level individuals (no concernsAction at all) match vacuously.
        about_cutting.equivalent_to = [
            semkg.Involvement & semkg.concernsAction.only(kb.CutTheApple)
        ]
    owlready2.sync_reasoner_hermit(world, infer_property_values=False, debug=0)
    assert set(cutting.descendants()) == {cutting, kb.CutTheApple}
    assert kb.CutTheApple in instrumented.descendants()
    nodes = {i.name for i in about_cutting.instances()}
    assert "Involvement_CutTheApple_Knife" in nodes and len(nodes) == len(thesis_kb.objects)


def test_cli_refuses_owl_options_for_other_targets(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from semkg.cli import main

    out = tmp_path / "kb.nt"
    kb = Path(__file__).resolve().parents[1] / "semkg/data/thesis_study.csv"
    assert main(["build", str(kb), "-o", str(tmp_path / "kb.ttl")]) == 0
    args = ["export", str(tmp_path / "kb.ttl"), "--to", "nt", "--import", "dul", "-o", str(out)]
    assert main(args) == 1
    assert "--import applies to --to owl only, not --to nt" in capsys.readouterr().err
    assert not out.exists()
    owl = tmp_path / "out" / "kb.owl"
    owl.parent.mkdir()
    args = ["export", str(tmp_path / "kb.ttl"), "--to", "owl", "--import", "dul", "-o", str(owl)]
    assert main(args) == 0
    assert (owl.parent / "catalog-v001.xml").is_file()


# ---------------------------------------------------------------- point 6: push and GraphML


def test_push_refuses_a_file_whose_suffix_names_no_rdf_format(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from semkg.cli import main

    graphml = tmp_path / "kb.graphml"
    graphml.write_text("<graphml/>", encoding="utf-8")
    assert main(["push", str(graphml), "--endpoint", "http://127.0.0.1:9/store"]) == 1
    assert (
        "kb.graphml: cannot tell the RDF serialisation from the suffix '.graphml'"
        in capsys.readouterr().err
    )


def test_graphml_nodes_have_labels_and_edges_an_undecided_flag(
    thesis_kb: KnowledgeBase, tmp_path: Path
) -> None:
    import networkx as nx

    from semkg.graph import write_graphml

    graph = nx.read_graphml(write_graphml(thesis_kb, tmp_path / "kb.graphml"))
    assert graph.nodes["object:knife"]["label"] == "knife"
    assert all(data["label"] == data["name"] for _, data in graph.nodes(data=True))
    flags = {(u, v): d["undecided"] for u, v, d in graph.edges(data=True)}
    assert all(isinstance(f, bool) for f in flags.values())
    jar = flags.get(
        ("action:light the candle", "object:jar"),
        flags.get(("object:jar", "action:light the candle")),
    )
    assert jar is True
    assert (
        flags.get(
            ("action:cut the apple", "object:knife"),
            flags.get(("object:knife", "action:cut the apple")),
        )
        is False
    )
