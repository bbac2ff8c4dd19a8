"""Names a package exports but imports only when first used.

``semkg`` and ``semkg.sparql`` map each public name to the module defining
it, so importing the package (the command line's help, the SPARQL workers)
does not pay for SciPy, rdflib and the other heavy libraries.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, MutableMapping
from typing import Any

__all__ = ["load_lazy"]


def load_lazy(
    package: str, table: Mapping[str, str], namespace: MutableMapping[str, Any], name: str
) -> Any:
    """The attribute *name* of *package*, imported from the module *table* names.

    The value is stored in *namespace* (the package's ``globals()``), so later
    look-ups find it without calling the package's ``__getattr__`` again.

    Raises
    ------
    AttributeError
        When *table* does not list *name*.
    """
    module = table.get(name)
    if module is None:
        raise AttributeError(f"module {package!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    namespace[name] = value
    return value
