"""Optional dependency groups ("extras") and the one-line error for a missing one.

The core install is numpy, scipy, rdflib, pyoxigraph and networkx (with rich
for the command line's tables, threadpoolctl for the prior's fit, and tomli
on Python 3.10). The rest is optional; a module that needs an extra imports
it in a ``try`` and turns the absence into :class:`~semkg.errors.MissingExtraError`::

    try:
        from starlette.applications import Starlette
    except ImportError as err:
        raise_missing(err, "semkg.serve", "serve")

Examples
--------
>>> require("numpy", "semkg", "plot").__name__
'numpy'
>>> EXTRAS["ros"]
('rosbags',)
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from types import ModuleType
from typing import NoReturn

from semkg.errors import MissingExtraError

__all__ = ["EXTRAS", "raise_missing", "require"]

#: Extra -> the top-level modules it installs (the names in pyproject.toml).
EXTRAS: Mapping[str, tuple[str, ...]] = {
    "ros": ("rosbags",),
    "serve": ("starlette", "uvicorn"),
    "plot": ("matplotlib",),
    "shacl": ("pyshacl",),
    "pandas": ("pandas",),
    "parquet": ("pyarrow",),
    "dask": ("dask", "distributed"),
    "reasoners": ("owlready2", "problog"),
    "notebook": ("ipykernel",),
}


def raise_missing(err: ImportError, feature: str, extra: str) -> NoReturn:
    """Raise :class:`MissingExtraError` if *err* is the absence of one of
    *extra*'s modules, else *err* itself (a broken install is not a missing extra).

    Parameters
    ----------
    err
        The :class:`ImportError` an import of the extra's library raised.
    feature
        What needs the extra, as the message starts (``"semkg.serve"``).
    extra
        A key of :data:`EXTRAS`.
    """
    missing = (err.name or "").split(".")[0]
    if missing in EXTRAS[extra]:
        raise MissingExtraError(feature, extra, missing) from err
    raise err


def require(module: str, feature: str, extra: str) -> ModuleType:
    """Import *module* (a library of *extra*) or raise :class:`MissingExtraError`."""
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise_missing(err, feature, extra)
