"""Links from a knowledge base's names to SOMA / DUL terms.

The links come from the curated file ``ontology/soma-links.toml``: object
names to SOMA object classes, the leading verb of an action name to a SOMA
task, and semkg's role hints to SOMA roles. Unknown names stay unlinked.

Examples
--------
>>> links = soma_links()
>>> links.object_class("Knife")
'http://www.ease-crc.org/ont/SOMA.owl#Knife'
>>> links.task("cut the apple")
'http://www.ease-crc.org/ont/SOMA.owl#Cutting'
>>> links.task("light the candle") is None
True
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from semkg.errors import ParameterError
from semkg.resources import ontology_file

__all__ = ["DUL", "SOMA", "SomaLinks", "normalise_name", "soma_links"]

#: Namespace of DUL's terms (also in SOMA's copy of DUL).
DUL = "http://www.ontologydesignpatterns.org/ont/dul/DUL.owl#"
#: Namespace of SOMA's terms.
SOMA = "http://www.ease-crc.org/ont/SOMA.owl#"


def normalise_name(name: str) -> str:
    """Lower-case words of a name, split on spaces, underscores and CamelCase.

    >>> normalise_name("CuttingBoard"), normalise_name("cut_the Apple"), normalise_name("TV")
    ('cutting board', 'cut the apple', 'tv')
    """
    spaced = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", " ", name)
    return " ".join(w.lower() for w in re.split(r"[\s_\-]+", spaced) if w)


@dataclass(frozen=True)
class SomaLinks:
    """The curated mapping: normalised names to full IRIs."""

    objects: dict[str, str]
    tasks: dict[str, str]
    roles: dict[str, str]

    def object_class(self, name: str) -> str | None:
        """The SOMA class of an object name, or None."""
        return self.objects.get(normalise_name(name))

    def task(self, action: str) -> str | None:
        """The SOMA task of an action name (by its first word), or None."""
        words = normalise_name(action).split()
        return self.tasks.get(words[0]) if words else None

    def role(self, hint: str) -> str | None:
        """The SOMA role of a semkg role hint (``"instrument"``), or None."""
        return self.roles.get(hint.lower())

    def all_iris(self) -> dict[str, str]:
        """Every linked IRI and the kind of term it must be in SOMA."""
        kinds = {iri: "object" for iri in self.objects.values()}
        kinds.update({iri: "task" for iri in self.tasks.values()})
        kinds.update({iri: "role" for iri in self.roles.values()})
        return kinds


def _section(data: dict[str, object], key: str, base: str, where: Path) -> dict[str, str]:
    section = data.get(key, {})
    if not isinstance(section, dict):
        raise ParameterError(f'{where}: [{key}] must be a table of name = "Term"')
    out: dict[str, str] = {}
    for name, term in section.items():
        if not isinstance(term, str) or not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", term):
            raise ParameterError(f"{where}: [{key}] {name} = {term!r} is not a term name")
        out[normalise_name(str(name))] = base + term
    return out


def load_links(path: str | Path) -> SomaLinks:
    """Read a links file of the form of ``ontology/soma-links.toml``.

    Raises
    ------
    ParameterError
        For a file that is not TOML or whose entries are not term names.
    """
    where = Path(path)
    try:
        data = tomllib.loads(where.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise ParameterError(f"{where}: cannot read the links file ({error})") from None
    base = data.get("soma", SOMA)
    if not isinstance(base, str):
        raise ParameterError(f"{where}: soma must be a namespace IRI")
    return SomaLinks(
        objects=_section(data, "objects", base, where),
        tasks=_section(data, "tasks", base, where),
        roles=_section(data, "roles", base, where),
    )


@lru_cache(maxsize=1)
def soma_links() -> SomaLinks:
    """The shipped links (``ontology/soma-links.toml``), read once."""
    return load_links(ontology_file("soma-links.toml"))
