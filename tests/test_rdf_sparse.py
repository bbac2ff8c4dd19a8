"""Sparse KBs as RDF: a node per stored pair, read back into an equal sparse KB,
checked, validated and served."""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pyoxigraph
import pytest
from rdflib.namespace import RDF
from scipy import special, stats

from semkg.episodes import CountTable, EpisodeSet
from semkg.errors import KBIntegrityError, RDFFormatError
from semkg.kb import KnowledgeBase
from semkg.namespace import SEMKG, SEMKG_IRI
from semkg.pairs import COUNT_NAMES, PairCounts
from semkg.rdf import kb_ntriples, read_kb, write_kb
from semkg.stats import LABELS

S = SEMKG_IRI
_EPISODE_ROWS: list[tuple[str, Mapping[str, str]]] = [
    # (action, {object present: "in_hand moved state_changed"}); objects not
    # listed were not present, so most action x object pairs have no evidence.
    *[("cut the apple", {"knife": "110", "apple": "001", "board": "000"})] * 6,
    *[("cut the apple", {"knife": "110", "apple": "011"})] * 3,
    *[("pour water", {"glass": "010", "bottle": "110", "jar": "000"})] * 5,
    *[("pour water", {"glass": "010", "bottle": "110", "cup": "010"})] * 2,
    *[("light the candle", {"lighter": "110", "candle": "001"})] * 4,
    *[("light the candle", {"lighter": "110", "candle": "001", "jar": "010"})] * 1,
    *[("write", {"pen": "110", "paper": "010", "cup": "000"})] * 4,
]
_OBJECTS = (
    "knife", "apple", "board", "glass", "bottle", "jar", "cup", "lighter", "candle", "pen",
    "paper", "spoon", "ladle",
)  # fmt: skip


def sparse_episodes(rows: Sequence[tuple[str, Mapping[str, str]]] = _EPISODE_ROWS) -> EpisodeSet:
    """Episodes where each action sees a few objects only (``spoon`` and ``ladle`` none)."""
    actions = tuple(dict.fromkeys(action for action, _ in rows))
    present = np.zeros((len(rows), len(_OBJECTS)), bool)
    flags = np.zeros((len(rows), len(_OBJECTS), 3), bool)
    for e, (_, seen) in enumerate(rows):
        for name, code in seen.items():
            present[e, _OBJECTS.index(name)] = True
            flags[e, _OBJECTS.index(name)] = [c == "1" for c in code]
    return EpisodeSet(
        episode_ids=tuple(f"e{e:03d}" for e in range(len(rows))),
        actions=actions,
        objects=_OBJECTS,
        action_index=np.array([actions.index(a) for a, _ in rows], np.intp),
        participants=tuple(f"p{e % 3}" for e in range(len(rows))),
        scenes=tuple(f"s{e % 2}" for e in range(len(rows))),
        present=present,
        flags=flags,
    )


@pytest.fixture(scope="module")
def episodes() -> EpisodeSet:
    return sparse_episodes()


@pytest.fixture(scope="module")
def table(episodes: EpisodeSet) -> CountTable:
    return episodes.counts()


def _nodes(path: Path) -> list[pyoxigraph.Quad]:
    return list(pyoxigraph.parse(path=str(path), format=pyoxigraph.RdfFormat.N_TRIPLES))


def _v(
    term: pyoxigraph.NamedNode | pyoxigraph.BlankNode | pyoxigraph.Literal | pyoxigraph.Triple,
) -> str:
    """A term's IRI, label or lexical form (semkg writes no triple terms)."""
    assert not isinstance(term, pyoxigraph.Triple)
    return term.value


def _every_pair(kb: KnowledgeBase) -> tuple[np.ndarray, np.ndarray]:
    a, o = np.divmod(np.arange(len(kb.actions) * len(kb.objects)), len(kb.objects))
    return a.astype(np.int64), o.astype(np.int64)


def assert_same_answers(got: KnowledgeBase, want: KnowledgeBase) -> None:
    """Every pair's values and every question's answer are identical."""
    a, o = _every_pair(want)
    mine, theirs = got.pair_values(a, o), want.pair_values(a, o)
    for name in ("labels", "confidence", "mean", "lower", "upper", "alpha", "beta", "masses"):
        np.testing.assert_array_equal(getattr(mine, name), getattr(theirs, name), err_msg=name)
    np.testing.assert_array_equal(mine.undecided, theirs.undecided)
    for action in want.actions:
        assert got.objects_for(action).to_dict() == want.objects_for(action).to_dict()
    for closed in (False, True):
        for observed in (["knife", "apple"], ["jar"], ["spoon"], {"glass": "010", "cup": "110"}):
            assert (
                got.actions_for(observed, closed_world=closed).to_dict()
                == want.actions_for(observed, closed_world=closed).to_dict()
            )


# -- the file ----------------------------------------------------------------


def test_a_sparse_file_holds_a_node_per_stored_pair_only(table: CountTable, tmp_path: Path) -> None:
    sparse = KnowledgeBase(layout="sparse").fit(table)
    dense = KnowledgeBase(layout="dense").fit(table)
    quads = _nodes(write_kb(sparse, tmp_path / "sparse.nt"))
    dense_quads = _nodes(write_kb(dense, tmp_path / "dense.nt"))
    kind = pyoxigraph.NamedNode(S + "Involvement")
    nodes = [q.subject for q in quads if q.object == kind]
    assert len(nodes) == int((table.episodes > 0).sum()) == len(sparse.pair_counts_)
    assert len(nodes) < table.episodes.size
    assert len([q for q in dense_quads if q.object == kind]) == table.episodes.size
    storage = [q for q in quads if q.predicate.value == S + "pairStorage"]
    assert [(_v(q.subject).rsplit("/", 1)[1], _v(q.object)) for q in storage] == [
        ("build", S + "EvidencePairs")
    ]
    assert not [q for q in dense_quads if q.predicate.value == S + "pairStorage"]
    # Each stored node holds what the dense file says of that pair, line for line.
    stored = {re.sub(r"_:r\d+", "_:r", line) for line in kb_ntriples(sparse)}
    for line in kb_ntriples(dense):
        if "Involvement_" in line and line.split(" ", 1)[0] in {f"<{_v(n)}>" for n in nodes}:
            assert line in stored


def test_writing_a_sparse_kb_builds_no_dense_array(
    table: CountTable, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    kb = KnowledgeBase(layout="sparse").fit(table)

    def refuse(self: KnowledgeBase) -> None:
        raise AssertionError("a dense (A, O) view was built")

    monkeypatch.setattr(KnowledgeBase, "_materialise", refuse)
    path = write_kb(kb, tmp_path / "kb.nt")
    back = read_kb(path)
    assert back.layout_ == "sparse" and back.equals(kb)


# -- round trips ---------------------------------------------------------------


@pytest.mark.parametrize("prior", ["hierarchical", "uniform", "3,1"])
@pytest.mark.parametrize("rule", ["bayes", "thesis"])
def test_round_trip_from_counts_is_exact(
    table: CountTable, tmp_path: Path, prior: str, rule: str
) -> None:
    kb = KnowledgeBase(layout="sparse", prior=prior, rule=rule).fit(table)
    back = read_kb(write_kb(kb, tmp_path / "kb.nt"))
    assert back.layout_ == "sparse" and back.equals(kb)
    assert back.pair_counts_.equals(kb.pair_counts_)
    assert_same_answers(back, kb)


@pytest.mark.parametrize("suffix", [".nt", ".ttl", ".jsonld"])
def test_round_trip_of_episodes_keeps_types_and_pseudo_counts(
    episodes: EpisodeSet, tmp_path: Path, suffix: str
) -> None:
    # Pseudo-counts on a pair without episodes store that pair too.
    pseudo = {("write", "spoon"): (4.0, 1.0), ("cut the apple", "knife"): (1.0, 2.0)}
    kb = KnowledgeBase(layout="sparse", pseudo_counts=pseudo).fit(episodes)
    assert (
        kb.pair_counts_.find(
            np.array([kb.action_index("write")]), np.array([kb.object_index("spoon")])
        )[0]
        >= 0
    )
    back = read_kb(write_kb(kb, tmp_path / f"kb{suffix}"))
    assert back.layout_ == "sparse" and back.equals(kb)
    assert back.get_params()["pseudo_counts"] == pseudo
    assert back.type_counts_ is not None
    np.testing.assert_array_equal(back.size_counts_, kb.size_counts_)
    assert back.temperatures_ == kb.temperatures_
    assert_same_answers(back, kb)
    # Written again, the file is the same (the build time included).
    again = write_kb(back, tmp_path / f"again{suffix}")
    assert again.read_bytes() == (tmp_path / f"kb{suffix}").read_bytes()


@pytest.mark.parametrize("prior", ["hierarchical", "jeffreys"])
def test_dense_and_sparse_answer_alike_after_a_round_trip(
    episodes: EpisodeSet, tmp_path: Path, prior: str
) -> None:
    dense = KnowledgeBase(layout="dense", prior=prior).fit(episodes)
    sparse = KnowledgeBase(layout="sparse", prior=prior).fit(episodes)
    dense_back = read_kb(write_kb(dense, tmp_path / "dense.ttl"))
    sparse_back = read_kb(write_kb(sparse, tmp_path / "sparse.ttl"))
    assert (dense_back.layout_, sparse_back.layout_) == ("dense", "sparse")
    assert sparse_back.equals(dense_back)
    assert_same_answers(sparse_back, dense_back)


def test_an_unseen_pair_follows_from_the_build_record(table: CountTable, tmp_path: Path) -> None:
    """What docs/design.md tells a reader to compute for a pair without a node."""
    kb = KnowledgeBase(layout="sparse").fit(table)
    path = write_kb(kb, tmp_path / "kb.nt")
    values: dict[tuple[str, str], float] = {}
    labels: dict[str, str] = {}
    for quad in _nodes(path):
        if isinstance(quad.object, pyoxigraph.Literal) and quad.predicate.value.startswith(S):
            try:
                values[(_v(quad.subject), quad.predicate.value[len(S) :])] = float(
                    quad.object.value
                )
            except ValueError:
                continue
        if quad.predicate.value == "http://www.w3.org/2000/01/rdf-schema#label":
            labels[_v(quad.object)] = _v(quad.subject)
    build = next(s for s, p in values if p == "priorIntercept")
    action, obj = labels["write"], labels["knife"]
    logit = (
        values[(build, "priorIntercept")]
        + values[(action, "priorEffect")]
        + values[(obj, "priorEffect")]
    )
    kappa, mu = values[(build, "priorConcentration")], special.expit(logit)
    prior = stats.beta(kappa * mu, kappa * (1 - mu))
    required, not_required = (
        values[(build, t)] for t in ("requiredThreshold", "notRequiredThreshold")
    )
    credible = values[(build, "credibleLevel")]
    masses = [
        prior.sf(required),
        prior.cdf(required) - prior.cdf(not_required),
        prior.cdf(not_required),
    ]
    pair = kb.pair("write", "knife")
    assert pair.episodes == 0
    assert pair.mean == pytest.approx(mu, rel=1e-12)
    assert pair.interval == pytest.approx(prior.interval(credible), rel=1e-9)
    assert pair.masses == pytest.approx(masses, rel=1e-9, abs=1e-12)
    assert pair.label is LABELS[int(np.argmax(masses))]  # the bayes rule
    assert pair.confidence == pytest.approx(max(masses), rel=1e-9)
    assert pair.undecided == (max(masses) < values[(build, "decisiveness")])


# -- checks ----------------------------------------------------------------------


def _lines(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines()


def _node_of(lines: list[str], action: str, obj: str) -> list[str]:
    node = f"<https://w3id.org/semkg/kb/Involvement_{action}_{obj}>"
    return [line for line in lines if line.startswith(node + " ")]


@pytest.fixture
def written(table: CountTable, tmp_path: Path) -> tuple[KnowledgeBase, Path]:
    kb = KnowledgeBase(layout="sparse", prior="uniform").fit(table)
    return kb, write_kb(kb, tmp_path / "kb.nt")


def test_a_written_sparse_file_is_consistent(written: tuple[KnowledgeBase, Path]) -> None:
    from semkg.validate import consistency_violations

    assert consistency_violations(written[1]) == []


def test_a_missing_evidence_node_is_found(written: tuple[KnowledgeBase, Path]) -> None:
    from semkg.validate import consistency_violations

    _, path = written
    lines = _lines(path)
    gone = set(_node_of(lines, "PourWater", "Jar"))
    assert gone
    path.write_text("\n".join(line for line in lines if line not in gone) + "\n")
    with pytest.raises(KBIntegrityError, match="is a node of a pair with evidence missing"):
        read_kb(path)
    found = consistency_violations(path)
    assert found[0].focus_node == "kb:PourWater"
    assert "pair with evidence missing" in found[0].message
    assert read_kb(path, trust=True).pair("pour water", "jar").episodes == 0


def test_a_node_without_evidence_is_found(table: CountTable, tmp_path: Path) -> None:
    from semkg.validate import consistency_violations

    sparse = KnowledgeBase(layout="sparse", prior="uniform").fit(table)
    dense = KnowledgeBase(layout="dense", prior="uniform").fit(table)
    path = write_kb(sparse, tmp_path / "kb.nt")
    # The dense file's node of a pair no episode showed, added to the sparse file.
    extra = _node_of(_lines(write_kb(dense, tmp_path / "dense.nt")), "Write", "Knife")
    assert extra and any('episodes> "0"' in line for line in extra)
    path.write_text(path.read_text() + "\n".join(extra) + "\n")
    with pytest.raises(KBIntegrityError, match="a node without evidence"):
        read_kb(path)
    found = consistency_violations(path)
    assert found[0].focus_node == "kb:Involvement_Write_Knife"
    assert "without evidence" in found[0].message


def test_a_second_node_for_a_pair_is_refused(written: tuple[KnowledgeBase, Path]) -> None:
    from semkg.validate import consistency_violations

    kb, path = written
    lines = _lines(path)
    copy = [
        line.replace("Involvement_PourWater_Jar>", "Involvement_PourWater_Jar_again>", 1)
        for line in _node_of(lines, "PourWater", "Jar")
    ]
    path.write_text("\n".join(lines + copy) + "\n")
    for trust in (False, True):
        with pytest.raises(RDFFormatError, match="two involvement nodes for action 'pour water'"):
            read_kb(path, trust=trust)
    (found,) = consistency_violations(path)
    assert "two involvement nodes" in found.message and "'jar'" in found.message


def test_a_dense_file_still_needs_every_node(table: CountTable, tmp_path: Path) -> None:
    dense = KnowledgeBase(layout="dense", prior="uniform").fit(table)
    path = write_kb(dense, tmp_path / "kb.nt")
    lines = _lines(path)
    gone = set(_node_of(lines, "Write", "Knife"))
    path.write_text("\n".join(line for line in lines if line not in gone) + "\n")
    with pytest.raises(RDFFormatError, match="no involvement node for action 'write'"):
        read_kb(path, trust=True)


def test_an_unknown_pair_storage_is_refused(written: tuple[KnowledgeBase, Path]) -> None:
    _, path = written
    path.write_text(path.read_text().replace(f"<{S}EvidencePairs>", f"<{S}SomePairs>"))
    with pytest.raises(RDFFormatError, match="pairStorage"):
        read_kb(path, trust=True)


def test_stored_counts_are_checked(written: tuple[KnowledgeBase, Path]) -> None:
    _, path = written
    text = path.read_text()
    node = "<https://w3id.org/semkg/kb/Involvement_PourWater_Glass>"
    edited = re.sub(
        re.escape(node) + r' (<[^>]*#movedEpisodes>) "\d+"',
        lambda m: f'{node} {m.group(1)} "99"',
        text,
    )
    assert edited != text
    path.write_text(edited)
    with pytest.raises(KBIntegrityError, match="movedEpisodes 99 is above episodes"):
        read_kb(path)


# -- a larger vocabulary, and serving ----------------------------------------------------


def test_a_large_sparse_vocabulary_round_trips(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    n_actions, n_objects, m = 150, 2000, 2000
    keys = np.unique(rng.integers(0, n_actions * n_objects, 2 * m))[:m]
    n = rng.integers(1, 6, keys.size)
    k = rng.integers(0, n + 1)
    counts = dict(
        episodes=n, involved=k, in_hand=k, moved=rng.integers(0, k + 1), state_changed=0 * k
    )
    pairs = PairCounts.from_arrays(
        [f"a{i}" for i in range(n_actions)],
        [f"o{j}" for j in range(n_objects)],
        keys // n_objects,
        keys % n_objects,
        counts,
    )
    kb = KnowledgeBase(layout="sparse").fit(pairs)
    back = read_kb(write_kb(kb, tmp_path / "kb.nt"))
    assert back.layout_ == "sparse" and back.equals(kb)
    for name in ("action", "object", *COUNT_NAMES):
        np.testing.assert_array_equal(getattr(back.pair_counts_, name), getattr(pairs, name))
    assert back.objects_for("a7").to_dict() == kb.objects_for("a7").to_dict()
    assert back.actions_for(["o1", "o2"]).to_dict() == kb.actions_for(["o1", "o2"]).to_dict()


def test_serving_a_sparse_kb(episodes: EpisodeSet, tmp_path: Path) -> None:
    from starlette.testclient import TestClient

    from semkg.serve import create_app

    kb = KnowledgeBase(layout="sparse").fit(episodes)
    path = write_kb(kb, tmp_path / "kb.ttl")
    with TestClient(create_app(path, workers=1)) as client:
        answer = client.get("/objects", params={"action": "pour water"})
        assert answer.status_code == 200
        assert answer.json() == json.loads(json.dumps(kb.objects_for("pour water").to_dict()))
        for flag, closed in (("false", False), ("true", True)):
            answer = client.get(
                "/actions", params={"objects": "glass:010, jar", "closed_world": flag}
            )
            assert answer.status_code == 200
            expected = kb.actions_for({"glass": "010", "jar": None}, closed_world=closed)
            assert answer.json() == json.loads(json.dumps(expected.to_dict()))


def test_pairs_required_by_their_prior_alone_get_their_axiom(
    table: CountTable, tmp_path: Path
) -> None:
    # Under a confident flat prior a pair no episode showed is required too.
    sparse = KnowledgeBase(layout="sparse", prior="40,1").fit(table)
    dense = KnowledgeBase(layout="dense", prior="40,1").fit(table)
    required = int((dense.labels_ == 0).sum())
    unseen = int(((dense.labels_ == 0) & (table.episodes == 0)).sum())
    assert unseen > 0
    quads = _nodes(write_kb(sparse, tmp_path / "kb.nt"))
    axioms = [q for q in quads if q.predicate.value.endswith("#someValuesFrom")]
    assert len(axioms) == required
    back = read_kb(tmp_path / "kb.nt")
    assert back.equals(sparse)
    assert_same_answers(back, dense)


# -- reading semkg's own N-Triples by blocks --------------------------------------


def _general(path: Path) -> KnowledgeBase:
    """The KB read with the general parser only."""
    from semkg.rdf._reader import _index_file, _index_to_kb

    return _index_to_kb(_index_file(path, "nt"))


@pytest.mark.parametrize("piece", [None, 3000])
def test_blocks_read_as_the_general_parser_does(
    episodes: EpisodeSet, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, piece: int | None
) -> None:
    from semkg.rdf import _blocks
    from semkg.rdf._reader import _index_blocks

    if piece is not None:  # many pieces, each cut before a node
        monkeypatch.setattr(_blocks, "PIECE", piece)
    pseudo = {("write", "spoon"): (4.0, 1.0), ("pour water", "jar"): (0.5, 1e-05)}
    kb = KnowledgeBase(layout="sparse", pseudo_counts=pseudo).fit(episodes)
    path = write_kb(kb, tmp_path / "kb.nt", node_index=False)  # the text is read
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kb.nt"]
    index = _index_blocks(path)
    assert index is not None and index.nodes is not None
    assert index.nodes.size == len(kb.pair_counts_)  # every node was read as a block
    assert not index.subjects(RDF.type, SEMKG.Involvement)  # none left to the general parser
    fast, general = read_kb(path, trust=True), _general(path)
    assert fast.equals(general) and fast.equals(kb)
    assert fast.get_params()["pseudo_counts"] == pseudo
    np.testing.assert_array_equal(fast.type_counts_, general.type_counts_)
    for name in ("action", "object", *COUNT_NAMES):
        np.testing.assert_array_equal(
            getattr(fast.pair_counts_, name), getattr(kb.pair_counts_, name)
        )


def test_another_layout_is_read_by_the_general_parser(episodes: EpisodeSet, tmp_path: Path) -> None:
    from semkg.rdf._reader import _index_blocks

    kb = KnowledgeBase(layout="sparse").fit(episodes)
    path = write_kb(kb, tmp_path / "kb.nt")
    path.write_text("\n".join(sorted(_lines(path))) + "\n")  # as a sorting tool leaves it
    index = _index_blocks(path)
    assert index is None or index.nodes is None or index.nodes.size == 0
    assert read_kb(path, trust=True).equals(kb)
    # A dense file is read as before.
    dense = KnowledgeBase(layout="dense").fit(episodes)
    assert read_kb(write_kb(dense, tmp_path / "dense.nt"), trust=True).equals(dense)


def test_a_node_line_the_blocks_do_not_take_is_never_skipped(
    written: tuple[KnowledgeBase, Path],
) -> None:
    _, path = written
    lines = _lines(path)
    at = next(
        i
        for i, line in enumerate(lines)
        if "Involvement_PourWater_Jar> " in line and "#episodes>" in line
    )
    lines.insert(at + 1, lines[at].replace('"', '"1', 1))  # a second episodes value
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RDFFormatError, match="values of https://w3id.org/semkg/ontology#episodes"):
        read_kb(path, trust=True)


def test_the_store_cache_keeps_a_sparse_kb(episodes: EpisodeSet, tmp_path: Path) -> None:
    from semkg.serve._load import load_snapshot
    from semkg.serve._store_cache import StoreCache

    kb = KnowledgeBase(layout="sparse").fit(episodes)
    path = write_kb(kb, tmp_path / "kb.nt")
    cache = StoreCache(tmp_path / "cache")
    first = load_snapshot(path, cache=cache)
    again = load_snapshot(path, cache=cache)
    assert (first.reused, again.reused) == (False, True)
    assert again.kb is not None and again.kb.layout_ == "sparse"
    assert again.triples == len(_nodes(path))
    assert_same_answers(again.kb, kb)


def test_role_hints_given_for_every_pair_write_the_same_file(table: CountTable) -> None:
    from semkg.roles import Role, role_hints, stored_role_hints

    kb = KnowledgeBase(layout="sparse", prior="uniform").fit(table)
    codes, confidence = stored_role_hints(kb)
    every = role_hints(kb)  # (A, O), from the small KB's dense view
    pairs = kb.pair_counts_
    np.testing.assert_array_equal(codes, every.codes[pairs.action, pairs.object])
    np.testing.assert_array_equal(confidence, every.confidence[pairs.action, pairs.object])
    assert (codes != Role.NONE.code).any()  # some stored pair has a hint
    mine = [line for line in kb_ntriples(kb) if "endedAtTime" not in line]
    given = [line for line in kb_ntriples(kb, roles=every) if "endedAtTime" not in line]
    assert mine == given
