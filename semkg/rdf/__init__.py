"""The knowledge base as RDF, in the KnowRob style of ``docs/design.md``, and back.

Shape (ABox over the TBox ``ontology/semkg.ttl``)::

    kb:CutTheApple rdfs:subClassOf semkg:Action ; rdfs:label "cut the apple"@en .
    kb:Knife rdfs:subClassOf semkg:Object ; rdfs:label "knife"@en .
    kb:Involvement_CutTheApple_Knife a semkg:Involvement ;
        semkg:action kb:CutTheApple ; semkg:object kb:Knife ;
        semkg:level semkg:Required ; semkg:confidence 0.96 ; semkg:alpha 31.0 ;
        semkg:logMean -0.03 ; semkg:logOneMinusMean -3.47 ; ...
    kb:CutTheApple semkg:totalLogOneMinusMean -7.8 .   # SPARQL has no log (queries/)
    kb:CutTheApple rdfs:subClassOf [ a owl:Restriction ;
        owl:onProperty semkg:requiresObject ; owl:someValuesFrom kb:Knife ] .
    kb:Knife rdfs:subClassOf kb:CuttingTool .           # a taxonomy's links
    kb:Spoon a owl:Class ; rdfs:label "spoon"@en .      # taxonomy classes no
    kb:Spoon rdfs:subClassOf kb:Cutlery .               #   episode observed
    kb:knowledgeBase a prov:Entity ; prov:wasGeneratedBy kb:build .
    kb:build a prov:Activity, semkg:KnowledgeBaseBuild ; semkg:decisionRule "bayes" ; ...

Writing streams (:mod:`semkg.rdf._writer`); reading builds a
:class:`~semkg.kb.KnowledgeBase` from the parameters the build records (rule,
prior, thresholds, pseudo-counts, taxonomy) and fits it to the stored counts
with the learned state it records, so the result equals the KB that was
written (:meth:`KnowledgeBase.equals`) and ``KnowledgeBase(**kb.get_params())``
refits it (:mod:`semkg.rdf._reader`).
"""

from __future__ import annotations

from semkg._rdfterms import RDF_FORMATS, guess_format, oxigraph_format
from semkg.rdf._reader import graph_to_kb, read_kb
from semkg.rdf._shape import (
    PREFIXES,
    ClassIris,
    IriMinter,
    build_time,
    class_iris,
    format_size_counts,
    format_type_counts,
    parse_size_counts,
    parse_type_counts,
)
from semkg.rdf._writer import kb_ntriples, kb_to_graph, new_graph, ntriples_stream, write_kb

__all__ = [
    "PREFIXES",
    "RDF_FORMATS",
    "ClassIris",
    "IriMinter",
    "build_time",
    "class_iris",
    "format_size_counts",
    "format_type_counts",
    "graph_to_kb",
    "guess_format",
    "kb_ntriples",
    "kb_to_graph",
    "new_graph",
    "ntriples_stream",
    "oxigraph_format",
    "parse_size_counts",
    "parse_type_counts",
    "read_kb",
    "write_kb",
]

# The public names are documented and imported as semkg.rdf's own.
for _name in __all__:
    _obj = globals()[_name]
    if getattr(_obj, "__module__", "").startswith("semkg.rdf."):
        _obj.__module__ = __name__
del _name, _obj
