"""Load an OWL file into owlready2, for the tests that reason over the export."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Any

import pytest


def load_ontology(path: Path) -> tuple[ModuleType, Any, Any]:
    """owlready2, a fresh ``World`` and the ontology of *path* loaded into it.

    The calling test is skipped when owlready2 (extra 'reasoners') is missing.
    """
    owlready2 = pytest.importorskip("owlready2", reason="owlready2 is missing (extra 'reasoners')")
    world = owlready2.World()
    return owlready2, world, world.get_ontology(path.as_uri()).load()
