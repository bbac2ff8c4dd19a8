"""A least-recently-used cache bounded by the bytes it holds, not by entries.

A cache keyed on query text and bounded by an entry count (``lru_cache``)
holds as many megabytes as clients send distinct megabyte queries; this one
counts what its keys and values occupy and drops the oldest entries past its
budget, so many distinct big queries cannot make the server grow.

Examples
--------
>>> cache = ByteBoundedCache(max_bytes=1000)
>>> cache.put("ASK {}", "ASK {}")
>>> cache.get("ASK {}")
'ASK {}'
>>> cache.put("x" * 2000, "too big to keep")
>>> len(cache), cache.nbytes <= cache.max_bytes
(1, True)
"""

from __future__ import annotations

import sys
import threading
from collections import OrderedDict
from collections.abc import Callable
from typing import Generic, TypeVar

from semkg.errors import ParameterError

__all__ = ["ByteBoundedCache"]

V = TypeVar("V")


def _string_bytes(key: str, value: object) -> int:
    """Memory of a string key and a value (the value's own strings included)."""
    size = sys.getsizeof(key) + sys.getsizeof(value)
    for attribute in getattr(value, "__dataclass_fields__", ()):
        size += sys.getsizeof(getattr(value, attribute))
    return size


class ByteBoundedCache(Generic[V]):
    """Map text keys to values, holding at most *max_bytes* of them.

    Parameters
    ----------
    max_bytes
        Budget for keys and values together; an entry larger than a quarter
        of it is never stored.
    sizeof
        Bytes one ``(key, value)`` pair occupies (default: ``sys.getsizeof``
        of the key, the value and a dataclass value's fields).
    """

    def __init__(self, max_bytes: int, *, sizeof: Callable[[str, V], int] = _string_bytes) -> None:
        if max_bytes < 1:
            raise ParameterError(f"max_bytes must be at least 1, found {max_bytes!r}")
        self.max_bytes = max_bytes
        self._sizeof = sizeof
        self._entries: OrderedDict[str, tuple[V, int]] = OrderedDict()
        self._nbytes = 0
        self._lock = threading.Lock()

    @property
    def nbytes(self) -> int:
        """Bytes held now (never more than ``max_bytes``)."""
        return self._nbytes

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, key: str) -> V | None:
        """The value stored for *key* (now the most recent), or None."""
        with self._lock:
            entry = self._entries.get(key)
            if entry is None:
                return None
            self._entries.move_to_end(key)
            return entry[0]

    def put(self, key: str, value: V) -> None:
        """Store *value* for *key*, dropping the oldest entries to fit."""
        size = self._sizeof(key, value)
        if size > self.max_bytes // 4:
            return
        with self._lock:
            old = self._entries.pop(key, None)
            if old is not None:
                self._nbytes -= old[1]
            while self._entries and self._nbytes + size > self.max_bytes:
                _, (_, dropped) = self._entries.popitem(last=False)
                self._nbytes -= dropped
            self._entries[key] = (value, size)
            self._nbytes += size

    def clear(self) -> None:
        """Drop every entry."""
        with self._lock:
            self._entries.clear()
            self._nbytes = 0
