"""SPARQL extension functions for confidence at query time.

``semkg:betaSF(alpha, beta, x)`` is ``P(theta >= x)`` under
``Beta(alpha, beta)``, ``semkg:betaCDF(alpha, beta, x)`` is ``P(theta <= x)``
and ``semkg:betaPPF(alpha, beta, q)`` the ``q`` quantile, all as
``xsd:double`` (the words of :mod:`scipy.stats`). They let a query ask "pairs
with P(theta >= 0.8) >= 0.95" without rebuilding the KB (see
``queries/confident_pairs.rq``). :func:`register_rdflib_functions` adds them
to rdflib's evaluator (once per process); :func:`oxigraph_functions` is the
``custom_functions`` mapping for :meth:`pyoxigraph.Store.query`. A plain
remote endpoint does not know them.

Examples
--------
>>> round(beta_sf(31.0, 1.0, 0.9), 4)
0.9618
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import pyoxigraph

if TYPE_CHECKING:
    from rdflib import Literal

# rdflib and SciPy are imported where they are used: the SPARQL workers of
# ``semkg serve`` load this module at start and need neither until a query
# calls a function. The IRIs are spelled out for the same reason (see
# ``semkg.namespace.SEMKG_IRI``, which imports rdflib; a test keeps them equal).
SEMKG_IRI = "https://w3id.org/semkg/ontology#"
_XSD_DOUBLE = "http://www.w3.org/2001/XMLSchema#double"

__all__ = [
    "EXTENSION_FUNCTIONS",
    "beta_cdf",
    "beta_ppf",
    "beta_sf",
    "oxigraph_functions",
    "register_rdflib_functions",
]


def _check(alpha: float, beta: float, x: float) -> None:
    if not (alpha > 0 and beta > 0 and 0 <= x <= 1):
        raise ValueError(f"need alpha > 0, beta > 0 and 0 <= x <= 1, got {alpha}, {beta}, {x}")


def beta_sf(alpha: float, beta: float, x: float) -> float:
    """``P(theta >= x)`` for ``theta ~ Beta(alpha, beta)``."""
    from scipy import special

    _check(alpha, beta, x)
    return float(special.betaincc(alpha, beta, x))


def beta_cdf(alpha: float, beta: float, x: float) -> float:
    """``P(theta <= x)`` for ``theta ~ Beta(alpha, beta)``."""
    from scipy import special

    _check(alpha, beta, x)
    return float(special.betainc(alpha, beta, x))


def beta_ppf(alpha: float, beta: float, q: float) -> float:
    """The ``q`` quantile of ``Beta(alpha, beta)``."""
    from scipy import special

    _check(alpha, beta, q)
    return float(special.betaincinv(alpha, beta, q))


#: Local name -> implementation of each extension function.
EXTENSION_FUNCTIONS: dict[str, Callable[[float, float, float], float]] = {
    "betaSF": beta_sf,
    "betaCDF": beta_cdf,
    "betaPPF": beta_ppf,
}

_registered = False


def register_rdflib_functions() -> None:
    """Register the functions with rdflib's SPARQL engine (idempotent)."""
    global _registered
    if _registered:
        return
    from rdflib import URIRef
    from rdflib.plugins.sparql.operators import register_custom_function

    for local, implementation in EXTENSION_FUNCTIONS.items():
        register_custom_function(
            URIRef(SEMKG_IRI + local), _rdflib_wrapper(local, implementation), override=True
        )
    _registered = True


def _rdflib_wrapper(
    local: str, implementation: Callable[[float, float, float], float]
) -> Callable[..., Literal]:
    from rdflib import Literal, URIRef
    from rdflib.plugins.sparql.sparql import SPARQLError

    def evaluate(*args: object) -> Literal:
        try:
            numbers = [float(a.toPython()) for a in args]  # type: ignore[attr-defined]
            if len(numbers) != 3:
                raise ValueError(f"takes 3 arguments, got {len(numbers)}")
            return Literal(implementation(*numbers), datatype=URIRef(_XSD_DOUBLE))
        except (AttributeError, TypeError, ValueError) as err:
            raise SPARQLError(f"semkg:{local}: {err}") from err

    return evaluate


def _oxigraph_wrapper(
    implementation: Callable[[float, float, float], float],
) -> Callable[..., pyoxigraph.Literal | None]:
    double = pyoxigraph.NamedNode(_XSD_DOUBLE)

    def evaluate(*args: object) -> pyoxigraph.Literal | None:
        try:
            numbers = [float(a.value) for a in args if isinstance(a, pyoxigraph.Literal)]
            if len(numbers) != 3 or len(args) != 3:
                return None
            value = implementation(*numbers)
        except (TypeError, ValueError):
            return None  # an unbound result, as for any SPARQL expression error
        lexical = repr(value) if math.isfinite(value) else "NaN"
        return pyoxigraph.Literal(lexical, datatype=double)

    return evaluate


OxigraphFunction = Callable[
    ..., pyoxigraph.NamedNode | pyoxigraph.BlankNode | pyoxigraph.Literal | pyoxigraph.Triple | None
]


def oxigraph_functions() -> dict[pyoxigraph.NamedNode, OxigraphFunction]:
    """The ``custom_functions`` argument of :meth:`pyoxigraph.Store.query`."""
    return {
        pyoxigraph.NamedNode(SEMKG_IRI + local): _oxigraph_wrapper(implementation)
        for local, implementation in EXTENSION_FUNCTIONS.items()
    }
