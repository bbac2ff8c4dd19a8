"""The node index beside a sparse KB's N-Triples: a trusted read of the unchanged
file takes its stored nodes from it, and gets exactly what parsing gives."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from semkg._digest import file_digest
from semkg.episodes import EpisodeSet
from semkg.kb import KnowledgeBase
from semkg.pairs import COUNT_NAMES
from semkg.rdf import _blocks, read_kb, write_kb
from semkg.rdf._nodeindex import INDEX_SUFFIX, index_path, read_node_index
from semkg.rdf._reader import _index_blocks
from tests.test_rdf_sparse import assert_same_answers, sparse_episodes

PSEUDO = {("write", "spoon"): (4.0, 1.0), ("pour water", "jar"): (0.5, 1e-05)}


@pytest.fixture(scope="module")
def episodes() -> EpisodeSet:
    return sparse_episodes()


@pytest.fixture()
def written(episodes: EpisodeSet, tmp_path: Path) -> tuple[KnowledgeBase, Path]:
    kb = KnowledgeBase(layout="sparse", pseudo_counts=PSEUDO).fit(episodes)
    return kb, write_kb(kb, tmp_path / "kb.nt")


def _parsed(path: Path) -> KnowledgeBase:
    """The trusted read of *path* with its node index out of the way."""
    hidden = path.with_name("elsewhere.npz")
    index_path(path).rename(hidden)
    try:
        return read_kb(path, trust=True)
    finally:
        hidden.rename(index_path(path))


class _Spy:
    """Counts the calls of the text reader of blocks."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        import semkg.rdf._reader as reader

        self.calls = 0
        real = _blocks.read_blocks

        def counted(*args: object, **kwargs: object) -> object:
            self.calls += 1
            return real(*args, **kwargs)  # type: ignore[arg-type]

        monkeypatch.setattr(reader, "read_blocks", counted)


def _same_nodes(got: _blocks.NodeTable, want: _blocks.NodeTable) -> None:
    """Two node tables hold the same nodes (IRIs by name, not number)."""
    names_got = sorted(got.iris, key=got.iris.__getitem__)
    names_want = sorted(want.iris, key=want.iris.__getitem__)
    a_got, o_got, c_got = got.arrays()
    a_want, o_want, c_want = want.arrays()
    assert [names_got[n] for n in a_got] == [names_want[n] for n in a_want]
    assert [names_got[n] for n in o_got] == [names_want[n] for n in o_want]
    np.testing.assert_array_equal(c_got, c_want)
    assert got.pseudo == want.pseudo
    assert got.types == want.types


def _arrays(index: Path) -> dict[str, Any]:
    """The arrays of a node index, to damage."""
    with np.load(index, allow_pickle=False) as stored:
        return {name: stored[name] for name in stored.files}


def _save(index: Path, arrays: dict[str, Any]) -> None:
    with index.open("wb") as handle:
        np.savez(handle, **arrays)


def test_the_index_holds_what_the_text_gives(written: tuple[KnowledgeBase, Path]) -> None:
    kb, path = written
    assert index_path(path).name == "kb.nt" + INDEX_SUFFIX
    found = read_node_index(path)
    assert found is not None
    nodes, head_bytes = found
    from_text = _index_blocks(path)
    assert from_text is not None and from_text.nodes is not None
    _same_nodes(nodes, from_text.nodes)
    assert nodes.size == len(kb.pair_counts_) and len(nodes.pseudo) == 2 and nodes.types
    # The nodes begin where the index says: the first stored node's line.
    text = path.read_bytes()
    assert text[:head_bytes].endswith(b"\n")
    assert text[head_bytes:].startswith(b"<") and b" <" in text[head_bytes:][:200]
    assert _blocks.TYPE_TAIL in text[head_bytes:][: text[head_bytes:].index(b"\n") + 1]
    assert _blocks.TYPE_TAIL not in text[:head_bytes]


def test_a_trusted_read_takes_the_index_and_equals_parsing(
    written: tuple[KnowledgeBase, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    kb, path = written
    parsed = _parsed(path)
    spy = _Spy(monkeypatch)
    fast = read_kb(path, trust=True)
    assert spy.calls == 0  # the nodes came from the index
    assert fast.equals(parsed) and fast.equals(kb)
    assert fast.get_params()["pseudo_counts"] == PSEUDO
    np.testing.assert_array_equal(fast.type_counts_, parsed.type_counts_)
    for name in ("action", "object", *COUNT_NAMES):
        np.testing.assert_array_equal(
            getattr(fast.pair_counts_, name), getattr(parsed.pair_counts_, name)
        )
    np.testing.assert_array_equal(fast.total_log_not_involved_, parsed.total_log_not_involved_)
    assert_same_answers(fast, parsed)


def test_a_checked_read_and_validation_never_use_the_index(
    written: tuple[KnowledgeBase, Path],
) -> None:
    from semkg.rdf._reader import read_kb_to_check

    kb, path = written
    _lie_in_index(path)
    in_file = int(kb.pair_counts_.episodes.sum())
    assert int(_parsed(path).pair_counts_.episodes.sum()) == in_file
    # Trusted, the index is taken as it is (it still describes the file by size and time) ...
    assert int(read_kb(path, trust=True).pair_counts_.episodes.sum()) == in_file + 1
    # ... checked or validated, the file alone counts.
    for read in (read_kb, read_kb_to_check):
        assert int(read(path).pair_counts_.episodes.sum()) == in_file


def _lie_in_index(path: Path) -> None:
    """Rewrite the index with one more episode on its first node (as a
    hand-made index could): only a read that uses it sees the difference."""
    target = index_path(path)
    arrays = _arrays(target)
    arrays["counts"][0, 0] += 1
    info = path.stat()
    _save(target, arrays)
    os.utime(path, ns=(info.st_atime_ns, info.st_mtime_ns))


def test_an_edited_file_is_parsed(
    written: tuple[KnowledgeBase, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    kb, path = written
    text = path.read_text()
    count = re.search(r'Involvement_Write_Pen> <[^>]*#episodes> "(\d+)"', text)
    assert count is not None
    edited = text[: count.start(1)] + str(int(count.group(1)) + 10) + text[count.end(1) :]
    path.write_text(edited)  # one byte longer: the size tells
    spy = _Spy(monkeypatch)
    back = read_kb(path, trust=True)
    assert spy.calls == 1
    assert back.pair_counts_.episodes.sum() == kb.pair_counts_.episodes.sum() + 10


def test_a_copy_is_hashed_and_an_edit_of_the_same_size_is_found(
    written: tuple[KnowledgeBase, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    kb, path = written
    meta = _meta(path)
    # A copy has another modification time: its bytes are hashed, and match.
    copy = tmp_path / "copy.nt"
    copy.write_bytes(path.read_bytes())
    index_path(copy).write_bytes(index_path(path).read_bytes())
    os.utime(copy, ns=(0, int(meta["file_mtime_ns"]) + 1))
    assert file_digest(copy) == meta["file_digest"]
    spy = _Spy(monkeypatch)
    assert read_kb(copy, trust=True).equals(kb) and spy.calls == 0
    # Same size, another time, other bytes: the digest differs and the text is read.
    text = copy.read_bytes()
    at = text.rindex(b'"1"^^')
    copy.write_bytes(text[:at] + b'"2"^^' + text[at + 5 :])
    os.utime(copy, ns=(0, int(meta["file_mtime_ns"]) + 2))
    assert copy.stat().st_size == meta["file_size"]
    back = read_kb(copy, trust=True)
    assert spy.calls == 1
    assert not back.equals(kb)


def _meta(path: Path) -> dict[str, Any]:
    with np.load(index_path(path), allow_pickle=False) as stored:
        meta = json.loads(str(stored["meta"]))
    assert isinstance(meta, dict)
    return meta


@pytest.mark.parametrize(
    "damage",
    ["empty", "garbage", "truncated", "version", "shape", "range", "negative", "missing array"],
)
def test_a_damaged_index_is_ignored(
    written: tuple[KnowledgeBase, Path], monkeypatch: pytest.MonkeyPatch, damage: str
) -> None:
    kb, path = written
    target = index_path(path)
    arrays = _arrays(target)
    meta = json.loads(str(arrays["meta"]))
    if damage == "empty":
        target.write_bytes(b"")
    elif damage == "garbage":
        target.write_bytes(b"not an npz file")
    elif damage == "truncated":
        target.write_bytes(target.read_bytes()[:200])
    else:
        if damage == "version":
            meta["version"] = 99
        elif damage == "shape":
            arrays["counts"] = arrays["counts"][:, :4]
        elif damage == "range":
            arrays["object"][0] = len(arrays["iris"])
        elif damage == "negative":
            arrays["counts"][0, 1] = -1
        elif damage == "missing array":
            del arrays["types"]
        arrays["meta"] = np.array(json.dumps(meta))
        _save(target, arrays)
    assert read_node_index(path) is None
    spy = _Spy(monkeypatch)
    assert read_kb(path, trust=True).equals(kb)
    assert spy.calls == 1  # read from the text


def test_an_index_of_pickled_objects_is_not_loaded(written: tuple[KnowledgeBase, Path]) -> None:
    kb, path = written
    target = index_path(path)
    arrays = _arrays(target)
    arrays["iris"] = np.array([object()], dtype=object)
    _save(target, arrays)
    assert read_node_index(path) is None
    assert read_kb(path, trust=True).equals(kb)


def test_only_sparse_n_triples_get_an_index_and_rewrites_drop_a_stale_one(
    episodes: EpisodeSet, tmp_path: Path
) -> None:
    sparse = KnowledgeBase(layout="sparse").fit(episodes)
    dense = KnowledgeBase(layout="dense").fit(episodes)
    path = write_kb(sparse, tmp_path / "kb.nt")
    assert index_path(path).is_file()
    write_kb(dense, path)  # a dense KB over it: the old index would describe another file
    assert not index_path(path).exists()
    write_kb(sparse, path)
    write_kb(sparse, path, node_index=False)
    assert not index_path(path).exists()
    write_kb(sparse, tmp_path / "kb.ttl")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kb.nt", "kb.ttl"]
    assert read_kb(path, trust=True).equals(read_kb(tmp_path / "kb.ttl", trust=True))


def test_a_failed_index_write_leaves_the_kb_without_an_index(
    written: tuple[KnowledgeBase, Path],
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    kb, path = written

    def broken(*args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device", str(index_path(path)))

    monkeypatch.setattr(np, "savez", broken)
    write_kb(kb, path)  # the KB is complete; its index only makes reading faster
    monkeypatch.undo()
    assert "without its node index" in caplog.text and "no space left" in caplog.text
    assert not index_path(path).exists()  # neither the new one nor the old
    assert read_kb(path, trust=True).equals(kb)
    assert not [p for p in path.parent.iterdir() if ".semkg-tmp-" in p.name]


def test_a_file_replaced_before_its_index_is_written_gets_none(
    written: tuple[KnowledgeBase, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    import semkg.rdf._writer as writer

    kb, path = written
    other = KnowledgeBase(layout="sparse", prior="uniform").fit(sparse_episodes())
    elsewhere = write_kb(other, path.with_name("other.nt"), node_index=False)
    real = writer._stored_node_table

    def replaced_meanwhile(*args: Any) -> Any:
        os.replace(elsewhere, path)  # another process writes the same path
        return real(*args)

    monkeypatch.setattr(writer, "_stored_node_table", replaced_meanwhile)
    write_kb(kb, path)
    assert not index_path(path).exists()
    assert read_kb(path, trust=True).equals(other)


def test_the_same_file_is_not_hashed_a_renamed_copy_is(
    written: tuple[KnowledgeBase, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    from semkg.rdf import _nodeindex

    kb, path = written
    hashed: list[Path] = []

    def counted(file: Path) -> str:
        hashed.append(file)
        return file_digest(file)

    monkeypatch.setattr(_nodeindex, "file_digest", counted)
    assert read_kb(path, trust=True).equals(kb) and hashed == []
    # The same bytes and time under another inode (saved by rename): hashed, then used.
    info = path.stat()
    copy = path.with_name("copy.tmp")
    copy.write_bytes(path.read_bytes())
    os.utime(copy, ns=(info.st_atime_ns, info.st_mtime_ns))
    os.replace(copy, path)
    spy = _Spy(monkeypatch)
    assert read_kb(path, trust=True).equals(kb)
    assert hashed == [path] and spy.calls == 0


@pytest.mark.parametrize("where", ["inside a line", "after the nodes"])
def test_an_index_with_a_wrong_offset_falls_back_to_the_text(
    written: tuple[KnowledgeBase, Path], monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    kb, path = written
    target = index_path(path)
    arrays = _arrays(target)
    meta = json.loads(str(arrays["meta"]))
    meta["head_bytes"] = meta["head_bytes"] - 7 if where == "inside a line" else meta["file_size"]
    arrays["meta"] = np.array(json.dumps(meta))
    _save(target, arrays)
    assert read_node_index(path) is not None  # the index itself is well formed
    spy = _Spy(monkeypatch)
    assert read_kb(path, trust=True).equals(kb)
    assert spy.calls == 1


def test_a_copy_with_a_known_digest_uses_the_originals_index_unhashed(
    written: tuple[KnowledgeBase, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from semkg._digest import copy_with_digest
    from semkg.rdf import _nodeindex
    from semkg.rdf._reader import read_copy

    kb, path = written
    private = tmp_path / "private"
    private.mkdir()
    copy = private / "kb.nt"
    digest = copy_with_digest(path, copy)  # no index beside the copy
    hashed: list[Path] = []

    def counted(file: Path) -> str:
        hashed.append(file)
        return file_digest(file)

    monkeypatch.setattr(_nodeindex, "file_digest", counted)
    spy = _Spy(monkeypatch)
    assert read_copy(copy, path, digest, trust=True).equals(kb)
    assert spy.calls == 0 and hashed == []
    # The original's index speaks for other bytes than the copy's: the text is read.
    text = copy.read_bytes()
    at = text.rindex(b'"1"^^')
    copy.write_bytes(text[:at] + b'"2"^^' + text[at + 5 :])
    assert not read_copy(copy, path, file_digest(copy), trust=True).equals(kb)
    assert spy.calls == 1
    # A checked read never takes an index: it reads the text.
    assert read_copy(path, path, digest).equals(kb) and spy.calls > 1
