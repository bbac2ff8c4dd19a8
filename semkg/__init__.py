"""semkg: which objects an action needs, learned from human demonstrations.

Episodes (one known action each; per object: grasped, moved, changed state)
become Beta posteriors per action x object pair; a decision rule labels each
pair *required*, *optional* or *not required* with a confidence; the
knowledge base answers objects-for-action and actions-for-objects and is
published as KnowRob-style RDF.

Examples
--------
>>> import semkg
>>> kb = semkg.KnowledgeBase().fit(semkg.thesis_episodes())
>>> kb.label("cut the apple", "knife").value
'required'
"""

from __future__ import annotations

__version__ = "0.1.0"

from typing import TYPE_CHECKING, Any

from semkg._lazy import load_lazy

if TYPE_CHECKING:
    from semkg.answers import ActionsForObjects, ObjectsForAction, PairSummary
    from semkg.data import thesis_episodes
    from semkg.episodes import CountTable, Criterion, EpisodeSet, write_episodes_csv
    from semkg.errors import (
        EpisodeFormatError,
        IngestError,
        NotFittedError,
        ParameterError,
        QueryError,
        RDFFormatError,
        SemkgError,
        UnknownNameError,
    )
    from semkg.kb import KnowledgeBase, check_is_fitted
    from semkg.pairs import PairCounts
    from semkg.priors import Prior, load_pseudo_counts, parse_prior
    from semkg.rdf import graph_to_kb, kb_to_graph, read_kb, write_kb
    from semkg.stats import BetaPosterior, DecisionRule, Label, Thresholds
    from semkg.tables import (
        load_counts,
        load_episodes,
        load_pair_counts,
        load_pair_tables,
        load_table,
        load_tables,
    )
    from semkg.taxonomy import Taxonomy, load_taxonomy

#: Public name -> the module defining it. The API is imported on first use,
#: so ``import semkg`` (and the command line's help) does not pay for SciPy,
#: rdflib and the other heavy libraries.
_LAZY: dict[str, str] = {
    **dict.fromkeys(("ActionsForObjects", "ObjectsForAction", "PairSummary"), "semkg.answers"),
    "thesis_episodes": "semkg.data",
    **dict.fromkeys(
        ("CountTable", "Criterion", "EpisodeSet", "write_episodes_csv"), "semkg.episodes"
    ),
    **dict.fromkeys(
        (
            "EpisodeFormatError",
            "IngestError",
            "NotFittedError",
            "ParameterError",
            "QueryError",
            "RDFFormatError",
            "SemkgError",
            "UnknownNameError",
        ),
        "semkg.errors",
    ),
    **dict.fromkeys(("KnowledgeBase", "check_is_fitted"), "semkg.kb"),
    "PairCounts": "semkg.pairs",
    **dict.fromkeys(("Prior", "load_pseudo_counts", "parse_prior"), "semkg.priors"),
    **dict.fromkeys(("graph_to_kb", "kb_to_graph", "read_kb", "write_kb"), "semkg.rdf"),
    **dict.fromkeys(("BetaPosterior", "DecisionRule", "Label", "Thresholds"), "semkg.stats"),
    **dict.fromkeys(
        (
            "load_counts",
            "load_episodes",
            "load_pair_counts",
            "load_pair_tables",
            "load_table",
            "load_tables",
        ),
        "semkg.tables",
    ),
    **dict.fromkeys(("Taxonomy", "load_taxonomy"), "semkg.taxonomy"),
}


def __getattr__(name: str) -> Any:
    return load_lazy(__name__, _LAZY, globals(), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "ActionsForObjects",
    "BetaPosterior",
    "CountTable",
    "Criterion",
    "DecisionRule",
    "EpisodeFormatError",
    "EpisodeSet",
    "IngestError",
    "KnowledgeBase",
    "Label",
    "NotFittedError",
    "ObjectsForAction",
    "PairCounts",
    "PairSummary",
    "ParameterError",
    "Prior",
    "QueryError",
    "RDFFormatError",
    "SemkgError",
    "Taxonomy",
    "Thresholds",
    "UnknownNameError",
    "__version__",
    "check_is_fitted",
    "graph_to_kb",
    "kb_to_graph",
    "load_counts",
    "load_episodes",
    "load_pair_counts",
    "load_pair_tables",
    "load_pseudo_counts",
    "load_table",
    "load_tables",
    "load_taxonomy",
    "parse_prior",
    "read_kb",
    "thesis_episodes",
    "write_episodes_csv",
    "write_kb",
]
