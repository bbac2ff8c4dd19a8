"""A checked read of a file semkg wrote compares it with the writer's output as
it is formatted (no triple held); any other file is checked statement by statement."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from semkg.errors import KBIntegrityError
from semkg.kb import KnowledgeBase
from semkg.rdf import read_kb, write_kb
from tests.test_rdf_sparse import sparse_episodes


class _Checks:
    """Counts the statement-by-statement checks of the reader."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        import semkg.rdf._reader as reader
        from semkg.consistency import check_read

        self.calls = 0
        real = check_read

        def counted(*args: object, **kwargs: object) -> object:
            self.calls += 1
            return real(*args, **kwargs)  # type: ignore[arg-type]

        monkeypatch.setattr(reader, "check_read", counted)


@pytest.fixture(scope="module", params=["dense", "sparse"])
def kb(request: pytest.FixtureRequest) -> KnowledgeBase:
    pseudo = {("write", "spoon"): (4.0, 1.0)}
    return KnowledgeBase(layout=request.param, pseudo_counts=pseudo).fit(sparse_episodes())


@pytest.mark.parametrize("suffix", [".nt", ".ttl", ".jsonld", ".rdf"])
def test_a_file_semkg_wrote_is_read_by_comparing_the_text(
    kb: KnowledgeBase, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, suffix: str
) -> None:
    path = write_kb(kb, tmp_path / f"kb{suffix}")
    checks = _Checks(monkeypatch)
    back = read_kb(path)
    assert checks.calls == 0
    assert back.equals(kb) and back.layout_ == kb.layout_


def test_a_changed_number_is_found_by_the_full_check(
    kb: KnowledgeBase, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write_kb(kb, tmp_path / "kb.nt")
    text = path.read_text()
    mean = re.search(r'#posteriorMean> "(0\.\d+)', text)
    assert mean is not None
    changed = f"{float(mean.group(1)) * 1.01!r}"
    path.write_text(text[: mean.start(1)] + changed + text[mean.end(1) :])
    checks = _Checks(monkeypatch)
    with pytest.raises(KBIntegrityError, match="posteriorMean"):
        read_kb(path)
    assert checks.calls == 1


def test_a_reordered_file_is_checked_statement_by_statement(
    kb: KnowledgeBase, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write_kb(kb, tmp_path / "kb.nt", node_index=False)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(reversed(lines)) + "\n")  # the same triples, another order
    checks = _Checks(monkeypatch)
    assert read_kb(path).equals(kb)
    assert checks.calls == 1


def test_a_file_with_bad_counts_is_refused(tmp_path: Path) -> None:
    # Grasped in 2 of 4 episodes, involved in none: the derived numbers do not
    # depend on the grasped count, so the rest of the file is still as written.
    kb = KnowledgeBase(layout="sparse", prior="uniform").fit(sparse_episodes())
    path = write_kb(kb, tmp_path / "kb.nt")
    text = path.read_text()
    grasped = re.search(r'Involvement_Write_Cup> <[^>]*#graspedEpisodes> "(0)"', text)
    assert grasped is not None
    path.write_text(text[: grasped.start(1)] + "2" + text[grasped.end(1) :])
    with pytest.raises(KBIntegrityError, match="involvedEpisodes 0 is below the largest"):
        read_kb(path)


def test_a_statement_after_the_last_line_is_found(
    kb: KnowledgeBase, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write_kb(kb, tmp_path / "kb.nt")
    node = path.read_text().splitlines()[-1].split(" ", 1)[0]
    with path.open("a") as handle:
        handle.write(f'{node} <https://w3id.org/semkg/ontology#confidence> "0.5" .\n')
    checks = _Checks(monkeypatch)
    with pytest.raises(KBIntegrityError):
        read_kb(path)
    assert checks.calls == 1


def test_a_file_of_another_semkg_version_is_read_by_comparing_the_text(
    kb: KnowledgeBase, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write_kb(kb, tmp_path / "kb.nt")
    text = path.read_text()
    older = re.sub(r"semkg/software/[^>]+>", "semkg/software/0.0.9>", text)
    assert older != text
    path.write_text(older)
    checks = _Checks(monkeypatch)
    assert read_kb(path).equals(kb)
    assert checks.calls == 0
