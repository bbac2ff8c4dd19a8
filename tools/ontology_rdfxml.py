"""Write ontology/NAME.owl (RDF/XML) beside every ontology/NAME.ttl.

owlready2 and some OWL tools read no Turtle; the RDF/XML copies are the same
graphs (tests/test_interop_owl.py checks that). rdflib's RDF/XML is not
byte-stable, so a copy whose graph already equals its Turtle file's is left
as it is. Run after editing a Turtle file::

    python tools/ontology_rdfxml.py
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

from rdflib import Graph
from rdflib.compare import isomorphic

from semkg._atomic import atomic_write

ONTOLOGY = Path(__file__).resolve().parent.parent / "ontology"


def rdfxml(turtle: Path) -> str:
    """The RDF/XML text of one Turtle file, with a note on where it comes from."""
    graph = Graph()
    graph.parse(turtle, format="turtle")
    out = io.BytesIO()
    graph.serialize(out, format="xml", encoding="utf-8")
    text = out.getvalue().decode("utf-8")
    declaration, _, body = text.partition("\n")
    note = (
        f"<!-- Generated from {turtle.name} by tools/ontology_rdfxml.py: edit the Turtle file. -->"
    )
    return f"{declaration}\n{note}\n{body}"


def _same_graph(turtle: Path, target: Path) -> bool:
    if not target.is_file():
        return False
    return isomorphic(Graph().parse(turtle, format="turtle"), Graph().parse(target, format="xml"))


def main() -> int:
    for turtle in sorted(ONTOLOGY.glob("*.ttl")):
        target = turtle.with_suffix(".owl")
        if _same_graph(turtle, target):
            print(f"unchanged {target.relative_to(ONTOLOGY.parent)}", file=sys.stderr)
            continue
        with atomic_write(target) as handle:
            handle.write(rdfxml(turtle))
        print(f"wrote {target.relative_to(ONTOLOGY.parent)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
