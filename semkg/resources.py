"""Where the shipped ontology and query files are.

In a wheel they live in ``semkg/_data/`` (hatchling force-include); in a
source checkout they are the repository's ``ontology/`` and ``queries/``.
Every other module asks here rather than building paths itself.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["ontology_dir", "ontology_file", "queries_dir"]

_CHECKOUT = Path(__file__).resolve().parent.parent


def _data_dir(name: str) -> Path:
    packaged = Path(str(resources.files("semkg") / "_data" / name))
    if packaged.is_dir():
        return packaged
    return _CHECKOUT / name


def ontology_dir() -> Path:
    """The folder of the Turtle ontology files."""
    return _data_dir("ontology")


def ontology_file(name: str) -> Path:
    """One ontology file, e.g. ``ontology_file("semkg.ttl")``."""
    return ontology_dir() / name


def queries_dir() -> Path:
    """The folder of the named SPARQL queries (``NAME.rq``)."""
    return _data_dir("queries")
