"""Write ontology/NAME.owl (RDF/XML) beside every ontology/NAME.ttl.

owlready2 and some OWL tools read no Turtle; the RDF/XML copies are the same
graphs (tests/test_interop_ontology.py checks that). Run after editing a
Turtle file::

    python tools/ontology_rdfxml.py
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

from rdflib import Graph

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


def main() -> int:
    for turtle in sorted(ONTOLOGY.glob("*.ttl")):
        target = turtle.with_suffix(".owl")
        target.write_text(rdfxml(turtle), encoding="utf-8")
        print(f"wrote {target.relative_to(ONTOLOGY.parent)}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
