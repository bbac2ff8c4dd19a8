"""SPARQL extension functions for confidence and priors at query time.

``semkg:betaSF(alpha, beta, x)`` is ``P(theta >= x)`` under
``Beta(alpha, beta)``, ``semkg:betaCDF(alpha, beta, x)`` is ``P(theta <= x)``
and ``semkg:betaPPF(alpha, beta, q)`` the ``q`` quantile, all as
``xsd:double`` (the words of :mod:`scipy.stats`). They let a query ask "pairs
with P(theta >= 0.8) >= 0.95" without rebuilding the KB (see
``queries/confident_pairs.rq``).

``semkg:expit(x)`` (``1 / (1 + exp(-x))``), ``semkg:log(x)`` and
``semkg:log1p(x)`` (``log(1 + x)``) are what SPARQL 1.1 lacks to compute a
pair's prior: the named queries use them for the pairs a sparse KB file
holds no node for (the hierarchical prior's mean ``expit(c + u_a + v_o)``,
the log-probabilities that score actions). ``semkg:log(0)`` is ``-INF``, as
``numpy.log`` gives it.

:func:`register_rdflib_functions` adds them to rdflib's evaluator (once per
process); :func:`oxigraph_functions` is the ``custom_functions`` mapping for
:meth:`pyoxigraph.Store.query`. A plain remote endpoint does not know them.

Examples
--------
>>> round(beta_sf(31.0, 1.0, 0.9), 4)
0.9618
>>> expit(0.0), log1p(0.0)
(0.5, 0.0)
"""

from __future__ import annotations

import functools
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
#: Results kept per Beta function: every pair without a node of a flat-prior
#: KB has the same prior, so a query asks the same values over and over.
_CACHED = 4096

__all__ = [
    "EXTENSION_FUNCTIONS",
    "beta_cdf",
    "beta_ppf",
    "beta_sf",
    "expit",
    "log",
    "log1p",
    "oxigraph_functions",
    "register_rdflib_functions",
]


def _check(alpha: float, beta: float, x: float) -> None:
    if not (alpha > 0 and beta > 0 and 0 <= x <= 1):
        raise ValueError(f"need alpha > 0, beta > 0 and 0 <= x <= 1, got {alpha}, {beta}, {x}")


@functools.lru_cache(maxsize=_CACHED)
def beta_sf(alpha: float, beta: float, x: float) -> float:
    """``P(theta >= x)`` for ``theta ~ Beta(alpha, beta)``."""
    from scipy import special

    _check(alpha, beta, x)
    return float(special.betaincc(alpha, beta, x))


@functools.lru_cache(maxsize=_CACHED)
def beta_cdf(alpha: float, beta: float, x: float) -> float:
    """``P(theta <= x)`` for ``theta ~ Beta(alpha, beta)``."""
    from scipy import special

    _check(alpha, beta, x)
    return float(special.betainc(alpha, beta, x))


@functools.lru_cache(maxsize=_CACHED)
def beta_ppf(alpha: float, beta: float, q: float) -> float:
    """The ``q`` quantile of ``Beta(alpha, beta)``."""
    from scipy import special

    _check(alpha, beta, q)
    return float(special.betaincinv(alpha, beta, q))


def expit(x: float) -> float:
    """The logistic function ``1 / (1 + exp(-x))``, as :func:`scipy.special.expit`."""
    from scipy import special

    return float(special.expit(x))


def log(x: float) -> float:
    """The natural logarithm of ``x >= 0`` (``-inf`` at 0, as :func:`numpy.log`)."""
    if not x >= 0:
        raise ValueError(f"need x >= 0, got {x}")
    return math.log(x) if x > 0 else -math.inf


def log1p(x: float) -> float:
    """``log(1 + x)`` for ``x >= -1``, accurate for small *x* (``-inf`` at -1)."""
    if not x >= -1:
        raise ValueError(f"need x >= -1, got {x}")
    return math.log1p(x) if x > -1 else -math.inf


#: Local name -> implementation of each extension function.
EXTENSION_FUNCTIONS: dict[str, Callable[..., float]] = {
    "betaSF": beta_sf,
    "betaCDF": beta_cdf,
    "betaPPF": beta_ppf,
    "expit": expit,
    "log": log,
    "log1p": log1p,
}

#: Local name -> number of arguments.
_ARITY: dict[str, int] = {"betaSF": 3, "betaCDF": 3, "betaPPF": 3, "expit": 1, "log": 1, "log1p": 1}

_registered = False

#: xsd:double lexical forms of the infinities (log(0) is -INF).
_NON_FINITE = {math.inf: "INF", -math.inf: "-INF"}


def register_rdflib_functions() -> None:
    """Register the functions with rdflib's SPARQL engine (idempotent)."""
    global _registered
    if _registered:
        return
    from rdflib import URIRef
    from rdflib.plugins.sparql.operators import register_custom_function

    for local, implementation in EXTENSION_FUNCTIONS.items():
        register_custom_function(
            URIRef(SEMKG_IRI + local),
            _rdflib_wrapper(local, implementation, _ARITY[local]),
            override=True,
        )
    _registered = True


def _rdflib_wrapper(
    local: str, implementation: Callable[..., float], arity: int
) -> Callable[..., Literal]:
    from rdflib import Literal, URIRef
    from rdflib.plugins.sparql.sparql import SPARQLError

    def evaluate(*args: object) -> Literal:
        try:
            numbers = [float(a.toPython()) for a in args]  # type: ignore[attr-defined]
            if len(numbers) != arity:
                raise ValueError(f"takes {arity} arguments, got {len(numbers)}")
            return Literal(implementation(*numbers), datatype=URIRef(_XSD_DOUBLE))
        except (AttributeError, TypeError, ValueError) as err:
            raise SPARQLError(f"semkg:{local}: {err}") from err

    return evaluate


def _oxigraph_wrapper(
    implementation: Callable[..., float], arity: int
) -> Callable[..., pyoxigraph.Literal | None]:
    double = pyoxigraph.NamedNode(_XSD_DOUBLE)
    literal = pyoxigraph.Literal

    def evaluate(*args: object) -> pyoxigraph.Literal | None:
        # Called once per solution row: the sparse KB queries call these for
        # every pair without a node, so the checks are kept to the minimum.
        if len(args) != arity:
            return None
        try:
            value = implementation(*[float(a.value) for a in args if isinstance(a, literal)])
        except (TypeError, ValueError):
            return None  # an unbound result, as for any SPARQL expression error
        lexical = repr(value) if math.isfinite(value) else _NON_FINITE.get(value, "NaN")
        return literal(lexical, datatype=double)

    return evaluate


OxigraphFunction = Callable[
    ..., pyoxigraph.NamedNode | pyoxigraph.BlankNode | pyoxigraph.Literal | pyoxigraph.Triple | None
]


def oxigraph_functions() -> dict[pyoxigraph.NamedNode, OxigraphFunction]:
    """The ``custom_functions`` argument of :meth:`pyoxigraph.Store.query`."""
    return {
        pyoxigraph.NamedNode(SEMKG_IRI + local): _oxigraph_wrapper(implementation, _ARITY[local])
        for local, implementation in EXTENSION_FUNCTIONS.items()
    }
