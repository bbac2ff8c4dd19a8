"""Table readers refuse or read every odd input correctly (issue 11, points 7 and 9),
and a fuzz test: nothing but semkg's own errors ever comes out of them."""

from __future__ import annotations

import contextlib
import json
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semkg.cli import main
from semkg.data import thesis_study_path
from semkg.errors import SemkgError
from semkg.priors import load_pseudo_counts
from semkg.tables import load_counts, load_episodes, load_table, load_tables

from .conftest import write

EPISODES = "episode,action,object,in_hand,moved,state_changed\n"
COUNTS = "action,object,episodes,in_hand,moved,state_changed\n"
ROW = {"episode": "e1", "action": "cut", "object": "knife", "in_hand": 1, "moved": 0,
       "state_changed": 0}  # fmt: skip

REFUSED = {
    "a CSV value over 131,072 characters": (
        COUNTS + "a," + "x" * 140_000 + ",3,1,1,0\n",
        ":2:",
        "field larger than field limit",
    ),
    "a count at 2^63": (COUNTS + f"a,o,{2**63},1,1,0\n", ":2:", "too large for a count"),
    "a count of 4,400 digits": (COUNTS + "a,o," + "9" * 4400 + ",1,1,0\n", ":2:", "too large"),
    "1_0 as a count": (COUNTS + "a,o,1_0,1,1,0\n", ":2:", "whole number, found '1_0'"),
    "Arabic-Indic digits as a count": (
        COUNTS + "a,o,\u0661\u0660,1,1,0\n",
        ":2:",
        "must be a whole number",
    ),
    "a NUL byte in a name": (COUNTS + "a,o\x00x,3,1,1,0\n", ":2:", "U+0000"),
    "U+2028 inside a quoted name": (EPISODES + 'e1,cut,"kn\u2028ife",1,0,0\n', ":2:", "U+2028"),
    "unquoted U+2028": (EPISODES + "e1,cut,kn\u2028ife,1,0,0\n", ":2:", "U+2028"),
    "a form feed in a name": (EPISODES + "e1,cut,kn\x0cife,1,0,0\n", ":2:", "U+000C"),
    "NEL in a name": (EPISODES + "e1,cut,kn\x85ife,1,0,0\n", ":2:", "U+0085"),
    "a control character in a participant": (
        "episode,action,object,in_hand,moved,state_changed,participant\n"
        "e1,cut,knife,1,0,0,p\x071\n",
        ":2:",
        "U+0007",
    ),
    "30,000 duplicate columns": (
        EPISODES.strip() + ",episode" * 30_000 + "\n",
        ":1:",
        "'episode' appears twice",
    ),
    "a JSON object as a name": (
        json.dumps({**ROW, "object": {"name": "knife"}}) + "\n",
        ":1:",
        "must be a string",
    ),
    "JSON nested 200,000 deep": (
        '{"episode": ' + "[" * 200_000 + "]" * 200_000 + "}\n",
        ":1:",
        "nested too deeply",
    ),  # fmt: skip
    "a JSON integer of 4,400 digits": (
        json.dumps(ROW).replace('"e1"', "9" * 4400) + "\n",
        ":1:",
        "not acceptable JSON",
    ),
    "a JSON key twice": ('{"episode": "e1", ' + json.dumps(ROW)[1:] + "\n", ":1:", "twice"),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_odd_tables_are_refused_in_one_line(tmp_path: Path, case: str) -> None:
    text, where, words = REFUSED[case]
    path = write(tmp_path / "t.csv", text)
    with pytest.raises(SemkgError) as caught:
        load_table(path)
    message = str(caught.value)
    assert f"{path}{where}" in message and words in message, message
    assert "\n" not in message and len(message) < 400


def test_line_numbers_count_the_lines_of_multi_line_records(tmp_path: Path) -> None:
    # A quoted flag spanning two lines is still "1"; the bad row after it
    # starts on line 4 of the file, not on the third record's "line 3".
    text = EPISODES + 'e1,cut,knife,"1\n",0,0\ne2,cut,knife,2,0,0\n'
    with pytest.raises(SemkgError, match=r"t\.csv:4: column 'in_hand'"):
        load_episodes(write(tmp_path / "t.csv", text))


def test_line_separators_inside_json_strings_do_not_split_records(tmp_path: Path) -> None:
    lines = [json.dumps({**ROW, "participant": "p1"}, ensure_ascii=False)]
    lines.append(json.dumps({**ROW, "episode": "e2", "participant": "p\u20282"},
                            ensure_ascii=False))  # fmt: skip
    with pytest.raises(SemkgError, match=r"t\.jsonl:2: column 'participant' .*U\+2028"):
        load_episodes(write(tmp_path / "t.jsonl", "\n".join(lines) + "\n"))


def test_unicode_names_and_windows_line_ends_are_read(tmp_path: Path) -> None:
    text = EPISODES + 'e1,schneiden,Messer ü,1,0,0\ne1,schneiden,"Brett, groß",0,1,0\n'
    episodes = load_episodes(write(tmp_path / "t.csv", text.replace("\n", "\r\n")))
    assert episodes.objects == ("Messer ü", "Brett, groß")


def test_latin1_tables_name_the_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "t.csv"
    path.write_bytes((EPISODES + "e1,cut,knife,1,0,0\ne2,cut,caf\xe9,1,0,0\n").encode("latin-1"))
    with pytest.raises(SemkgError, match=r"t\.csv:3: not UTF-8 text \(byte 0xe9\)"):
        load_table(path)
    assert main(["build", str(path), "-o", str(tmp_path / "kb.ttl")]) == 1
    assert capsys.readouterr().err.count("\n") == 1 and not (tmp_path / "kb.ttl").exists()


def test_huge_pseudo_counts_are_refused(tmp_path: Path) -> None:
    for value in ("1e308", "1_0", "nan", "-1"):
        path = write(tmp_path / "p.csv", f"action,object,alpha,beta\ncut,knife,{value},1\n")
        with pytest.raises(SemkgError, match=r"p\.csv:2: column 'alpha' must be a number"):
            load_pseudo_counts(path)
    path = write(tmp_path / "p.csv", "action,object,alpha,beta\ncut,knife,2.5,1e3\n")
    assert load_pseudo_counts(path) == {("cut", "knife"): (2.5, 1000.0)}


def test_a_directory_as_a_table_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(SemkgError, match="is a directory"):
        load_table(tmp_path)


# -- fuzz ------------------------------------------------------------------------------

_ODD = ["", " ", ",", '"', '""', "\n", "\r", "\r\n", "\u2028", "\x85", "\x0c", "\x00", "\t",
        "1_0", "\u0661", "-1", "1.5", "1e3", str(2**63), "9" * 5000, "{", "}", "[", "true",
        "nan", "inf", "ü", "\ufeff", "null", "x" * 140_000]  # fmt: skip
_CELLS = st.one_of(
    st.sampled_from(["0", "1", "true", "false", "e1", "e2", "cut", "knife", "30", "3"]),
    st.sampled_from(_ODD),
    st.text(max_size=8),
)
_HEADERS = st.sampled_from(
    [
        EPISODES.strip().split(","),
        COUNTS.strip().split(","),
        [*COUNTS.strip().split(","), "involved"],
        ["episode", "action", "object", "involvement_type", "participant", "scene"],
        ["action", "object", "alpha", "beta"],
    ]
)


@st.composite
def _csv_texts(draw: st.DrawFn) -> bytes:
    header = list(draw(_HEADERS))
    if draw(st.booleans()):
        header = draw(st.permutations(header))
    if draw(st.integers(0, 5)) == 0:
        header.append(draw(_CELLS))
    rows = draw(st.lists(st.lists(_CELLS, min_size=len(header) - 1, max_size=len(header) + 1),
                         max_size=6))  # fmt: skip
    quote = draw(st.booleans())

    def cell(value: str) -> str:
        return '"' + value.replace('"', '""') + '"' if quote else value

    text = "\n".join(",".join(cell(v) for v in row) for row in [header, *rows])
    encoding = draw(st.sampled_from(["utf-8", "utf-8", "utf-8-sig", "latin-1", "utf-16"]))
    return text.encode(encoding, errors="replace")


_JSON_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.sampled_from(_ODD)),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=3)
    ),  # fmt: skip
    max_leaves=6,
)


@st.composite
def _jsonl_texts(draw: st.DrawFn) -> bytes:
    header = draw(_HEADERS)
    lines = []
    for _ in range(draw(st.integers(1, 5))):
        keys = draw(st.lists(st.sampled_from([*header, "extra"]), max_size=len(header) + 1))
        record = {key: draw(st.one_of(_CELLS, _JSON_VALUES)) for key in keys}
        line = json.dumps(record, ensure_ascii=draw(st.booleans()))
        if draw(st.integers(0, 6)) == 0:
            line = line[: draw(st.integers(0, len(line)))]
        lines.append(line)
    separator = draw(st.sampled_from(["\n", "\r\n", "\u2028", "\n\n"]))
    return separator.join(lines).encode("utf-8")


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.one_of(_csv_texts(), _jsonl_texts(), st.binary(max_size=200)))
def test_fuzz_table_readers_raise_only_semkg_errors(data: bytes) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "t.csv"
        path.write_bytes(data)
        for reader in (load_table, load_episodes, load_counts, load_pseudo_counts):
            try:
                reader(path)
            except SemkgError as err:
                assert "\n" not in str(err)
        with contextlib.suppress(SemkgError):
            load_tables([path, path])


def test_a_latin1_query_file_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    query = tmp_path / "q.rq"
    query.write_bytes('# summary: x\nSELECT * WHERE { ?s ?p "café" }\n'.encode("latin-1"))
    kb = tmp_path / "kb.ttl"
    assert main(["build", str(thesis_study_path()), "-o", str(kb)]) == 0
    capsys.readouterr()
    assert main(["sparql", str(query), "--kb", str(kb)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "q.rq:2: not UTF-8 text" in err


def test_a_latin1_pose_table_is_an_ingest_error(tmp_path: Path) -> None:
    from semkg.errors import IngestError
    from semkg.ingest.config import IngestConfig
    from semkg.ingest.readers import read_recording

    pose = tmp_path / "r1.csv"
    pose.write_bytes("time,frame,x,y,z\n0.0,knife,0,0,0\n0.1,café,0,0,0\n".encode("latin-1"))
    # An IngestError (not a UnicodeDecodeError) is what --keep-going skips.
    with pytest.raises(IngestError, match=r"r1\.csv: line 3: not UTF-8 text \(byte 0xe9\)"):
        read_recording(pose, IngestConfig())
