"""Object taxonomies: posteriors for parent classes, counted per episode.

A taxonomy maps object classes to their parents (``knife -> cutting tool``,
``butter knife -> cutting tool``). :func:`expand_episodes` adds every
ancestor as an object of its own: in an episode it is *present* when any of
its descendants is present and meets a criterion when any descendant does,
so "slice" can require a *cutting tool* even when knife and butter knife
each fall below the threshold.

With counts only this cannot be done: the number of episodes in which *any*
child was involved is not a function of the per-child counts (two children
each involved in half the episodes may be involved in the same half or in
complementary halves). :func:`count_bounds` gives what counts do determine:
the bounds ``max_c k_c <= k_parent <= min(n, sum_c k_c)``.

Sources: a CSV ``object,parent`` (one row per link; several rows give
several parents) or RDF (Turtle and friends) with ``rdfs:subClassOf``
between classes named by their ``rdfs:label`` (or IRI local name).

Examples
--------
>>> tax = Taxonomy({"knife": ("cutting tool",), "butter knife": ("cutting tool",)})
>>> tax.ancestors("knife")
('cutting tool',)
>>> tax.descendants("cutting tool")
('butter knife', 'knife')
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from semkg._rdfterms import RDF_FORMATS
from semkg.episodes import CountTable, EpisodeSet
from semkg.errors import EpisodeFormatError, ParameterError, first_line

__all__ = [
    "CountBounds",
    "Taxonomy",
    "count_bounds",
    "expand_episodes",
    "load_taxonomy",
]

#: rdflib format names of the RDF files a taxonomy may be read from.
_RDF_SUFFIXES = {**RDF_FORMATS, ".n3": "n3"}


@dataclass(frozen=True)
class Taxonomy:
    """Parents of object classes (a directed acyclic graph).

    Parameters
    ----------
    parents
        ``{child: (parent, ...)}``.
    source
        Where the taxonomy was read from (for messages).

    Raises
    ------
    ParameterError
        When a class is its own ancestor (a cycle) or its own parent.
    """

    parents: Mapping[str, tuple[str, ...]]
    source: str = field(default="taxonomy")

    def __post_init__(self) -> None:
        clean = {str(c): tuple(dict.fromkeys(str(p) for p in ps)) for c, ps in self.parents.items()}
        object.__setattr__(self, "parents", clean)
        for child in clean:
            if child in self._ancestors(child):
                raise ParameterError(f"{self.source}: taxonomy has a cycle through {child!r}")

    def _ancestors(self, name: str) -> dict[str, None]:
        """Breadth-first: nearest ancestors first; each name once."""
        seen: dict[str, None] = {}
        queue = list(self.parents.get(name, ()))
        while queue:
            parent = queue.pop(0)
            if parent not in seen:
                seen[parent] = None
                queue.extend(self.parents.get(parent, ()))
        return seen

    def ancestors(self, name: str) -> tuple[str, ...]:
        """Every class above *name*, nearest first."""
        return tuple(self._ancestors(name))

    @property
    def classes(self) -> tuple[str, ...]:
        """Every name that occurs, children and parents, sorted."""
        names = set(self.parents)
        for ps in self.parents.values():
            names.update(ps)
        return tuple(sorted(names))

    @property
    def parent_classes(self) -> tuple[str, ...]:
        """Names that are some class's parent, sorted."""
        return tuple(sorted({p for ps in self.parents.values() for p in ps}))

    def descendants(self, name: str) -> tuple[str, ...]:
        """Every class below *name*, sorted."""
        return tuple(sorted(c for c in self.classes if name in self._ancestors(c)))

    def links(self) -> Iterable[tuple[str, str]]:
        """``(child, parent)`` pairs, sorted."""
        for child in sorted(self.parents):
            for parent in self.parents[child]:
                yield child, parent


def load_taxonomy(path: str | os.PathLike[str]) -> Taxonomy:
    """Read a taxonomy from CSV (``object,parent``) or RDF (``rdfs:subClassOf``).

    Raises
    ------
    EpisodeFormatError
        For a missing file, a CSV without the two columns or with an empty
        name (file and line named), or RDF that does not parse.
    ParameterError
        For a cycle.
    """
    file = Path(path)
    if not file.is_file():
        raise EpisodeFormatError(f"{file}: no such file")
    if file.suffix.lower() in _RDF_SUFFIXES:
        return _load_rdf(file)
    with file.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        header = [h.strip() for h in reader.fieldnames or []]
        if header[:2] != ["object", "parent"] and set(header) != {"object", "parent"}:
            raise EpisodeFormatError(
                f"{file}:1: a taxonomy CSV needs the columns object,parent, "
                f"found {','.join(header)!r}"
            )
        parents: dict[str, list[str]] = {}
        for line_no, row in enumerate(reader, start=2):
            child = (row.get("object") or "").strip()
            parent = (row.get("parent") or "").strip()
            if not child or not parent:
                raise EpisodeFormatError(f"{file}:{line_no}: empty object or parent name")
            parents.setdefault(child, []).append(parent)
    if not parents:
        raise EpisodeFormatError(f"{file}: the taxonomy has a header but no rows")
    return Taxonomy({c: tuple(ps) for c, ps in parents.items()}, source=str(file))


def _local_name(iri: str) -> str:
    tail = re.split(r"[/#]", iri.rstrip("/#"))[-1]
    return tail or iri


def _load_rdf(file: Path) -> Taxonomy:
    from rdflib import Graph, URIRef
    from rdflib.namespace import RDFS

    graph = Graph(bind_namespaces="none")
    try:
        graph.parse(file, format=_RDF_SUFFIXES[file.suffix.lower()])
    except Exception as err:  # rdflib raises many unrelated types on bad input
        raise EpisodeFormatError(f"{file}: cannot parse as RDF ({first_line(err)})") from err

    def name(node: Any) -> str:
        labels = sorted(str(label) for label in graph.objects(node, RDFS.label))
        return labels[0] if labels else _local_name(str(node))

    parents: dict[str, list[str]] = {}
    for child, parent in graph.subject_objects(RDFS.subClassOf):
        if isinstance(child, URIRef) and isinstance(parent, URIRef):
            parents.setdefault(name(child), []).append(name(parent))
    return Taxonomy({c: tuple(sorted(ps)) for c, ps in parents.items()}, source=str(file))


def expand_episodes(episodes: EpisodeSet, taxonomy: Taxonomy) -> EpisodeSet:
    """Add every ancestor of the episodes' objects as an object of its own.

    Per episode, an ancestor is present when any descendant is present and
    meets each criterion when any descendant does (an ancestor that is also
    observed itself keeps its own observations as well). Only ancestors of
    objects in *episodes* are added, after the objects, in sorted order;
    taxonomy classes that occur in no episode are ignored.

    Examples
    --------
    >>> import numpy as np
    >>> flags = np.zeros((2, 2, 3), bool); flags[0, 0, 0] = flags[1, 1, 0] = True
    >>> es = EpisodeSet(("e1", "e2"), ("slice",), ("knife", "butter knife"), np.array([0, 0]),
    ...                 ("", ""), ("", ""), np.ones((2, 2), bool), flags)
    >>> tax = Taxonomy({"knife": ("cutting tool",), "butter knife": ("cutting tool",)})
    >>> out = expand_episodes(es, tax)
    >>> out.objects, out.counts().involved.tolist()
    (('knife', 'butter knife', 'cutting tool'), [[1, 1, 2]])
    """
    index = {o: j for j, o in enumerate(episodes.objects)}
    members: dict[str, list[int]] = {}
    for obj, j in index.items():
        for ancestor in taxonomy.ancestors(obj):
            members.setdefault(ancestor, []).append(j)
    if not members:
        return episodes
    added = sorted(a for a in members if a not in index)
    objects = episodes.objects + tuple(added)
    present = np.zeros((len(episodes), len(objects)), dtype=bool)
    flags = np.zeros((len(episodes), len(objects), 3), dtype=bool)
    present[:, : len(index)] = episodes.present
    flags[:, : len(index)] = episodes.flags
    full = {o: j for j, o in enumerate(objects)}
    for ancestor, cols in members.items():
        target = full[ancestor]
        present[:, target] |= episodes.present[:, cols].any(axis=1)
        flags[:, target] |= episodes.flags[:, cols].any(axis=1)
    return EpisodeSet(
        episode_ids=episodes.episode_ids,
        actions=episodes.actions,
        objects=objects,
        action_index=episodes.action_index,
        participants=episodes.participants,
        scenes=episodes.scenes,
        present=present,
        flags=flags,
        sources=episodes.sources,
    )


@dataclass(frozen=True, eq=False)
class CountBounds:
    """What a count table tells about parent classes.

    ``lower`` and ``upper`` are ``(A, P)`` bounds of the episodes in which
    some descendant was involved; ``episodes`` the ``(A, P)`` episode counts
    where they are determined (all descendants present in the same
    episodes: their common count) and -1 where they are not.
    """

    actions: tuple[str, ...]
    parents: tuple[str, ...]
    lower: NDArray[np.int64]
    upper: NDArray[np.int64]
    episodes: NDArray[np.int64]


def count_bounds(counts: CountTable, taxonomy: Taxonomy) -> CountBounds:
    """Bounds on the parent classes' involvement from counts alone.

    The exact count needs per-episode data (:func:`expand_episodes`); from
    counts, ``max_c k_c <= k_parent <= min(n, sum_c k_c)`` when every
    descendant was present in the same episodes (equal ``n``, as in a study
    where every object is in every scene). Where the descendants' ``n``
    differ, the parent's ``n`` is unknown and ``episodes`` is -1.
    """
    index = {o: j for j, o in enumerate(counts.objects)}
    parents = sorted({a for o in counts.objects for a in taxonomy.ancestors(o)})
    shape = (len(counts.actions), len(parents))
    lower = np.zeros(shape, np.int64)
    upper = np.zeros(shape, np.int64)
    n_out = np.full(shape, -1, np.int64)
    for p, parent in enumerate(parents):
        cols = [index[c] for c in taxonomy.descendants(parent) if c in index]
        n = counts.episodes[:, cols]
        k = counts.involved[:, cols]
        same = (n == n[:, [0]]).all(axis=1)
        lower[:, p] = k.max(axis=1)
        upper[:, p] = np.where(same, np.minimum(n[:, 0], k.sum(axis=1)), k.sum(axis=1))
        n_out[:, p] = np.where(same, n[:, 0], -1)
    return CountBounds(counts.actions, tuple(parents), lower, upper, n_out)
