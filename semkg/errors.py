"""The exception hierarchy of semkg.

Every error semkg raises on purpose derives from :class:`SemkgError`, so a
caller can catch the whole family at once; most also derive from
:class:`ValueError` because they report a bad value the caller gave. The
message always names the file, line, value or name at fault, in one line, so
the CLI can print it as it is.
"""

from __future__ import annotations

__all__ = [
    "EpisodeFormatError",
    "IngestError",
    "KBIntegrityError",
    "MissingExtraError",
    "NotFittedError",
    "OutputError",
    "ParameterError",
    "QueryError",
    "RDFFormatError",
    "SemkgError",
    "UnknownNameError",
    "ValidationError",
    "first_line",
]


def first_line(err: BaseException) -> str:
    """The first line of an exception's message (its type's name when it has
    none): what a one-line error quotes of a library's multi-line one.

    Examples
    --------
    >>> first_line(ValueError("bad token\\n  at line 3")), first_line(KeyError())
    ('bad token', 'KeyError')
    """
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


class SemkgError(Exception):
    """Base class of every error semkg raises on purpose."""


class EpisodeFormatError(SemkgError, ValueError):
    """An episodes, counts, prior or manifest table is malformed.

    The message names the file, the line (1-based, header = line 1) and the
    offending value.
    """


class ParameterError(SemkgError, ValueError):
    """A parameter (threshold, prior, rule, format, ...) has an invalid value."""


class UnknownNameError(SemkgError, ValueError):
    """An action or object name is not in the knowledge base.

    The message suggests the closest known names.
    """


class NotFittedError(SemkgError, RuntimeError):
    """A :class:`~semkg.kb.KnowledgeBase` was used before ``fit``."""


class QueryError(SemkgError, ValueError):
    """A SPARQL query file, parameter or endpoint answer is not acceptable."""


class RDFFormatError(SemkgError, ValueError):
    """An RDF file cannot be read back as a semkg knowledge base."""


class IngestError(SemkgError, ValueError):
    """A raw recording, manifest or topic configuration cannot be ingested."""


class ValidationError(SemkgError, ValueError):
    """A knowledge base violates the SHACL shapes of ``ontology/shapes.ttl``.

    The message names the first offending node and the number of violations.
    """


class KBIntegrityError(RDFFormatError):
    """A KB file's stored values do not follow from its own counts and parameters.

    Raised when a KB is read without ``trust``: the message names the first
    inconsistent node and value and how many more problems there are.
    """


class OutputError(SemkgError, OSError):
    """An output file cannot be written (missing folder, a directory in the
    way, a read-only or full file system, ...).

    The message names the file and the cause; nothing is left half-written.
    """


class MissingExtraError(SemkgError, ImportError):
    """A feature needs an optional dependency group ("extra") that is not installed.

    The message names the extra and the command that installs it, e.g.
    ``semkg.serve needs the 'serve' extra: python -m pip install 'semkg[serve]'``;
    :attr:`extra` is its name and :attr:`feature` what needed it.
    """

    def __init__(self, feature: str, extra: str, module: str) -> None:
        super().__init__(
            f"{feature} needs the {extra!r} extra: python -m pip install 'semkg[{extra}]'",
            name=module,
        )
        self.feature = feature
        self.extra = extra

    def __reduce__(self) -> tuple[type[MissingExtraError], tuple[str, str, str]]:
        # rebuilt from its three fields when it crosses a process boundary
        return type(self), (self.feature, self.extra, self.name or "")
