"""Tests of semkg.taxonomy: parent classes counted per episode."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from semkg.errors import EpisodeFormatError, ParameterError
from semkg.kb import KnowledgeBase
from semkg.taxonomy import Taxonomy, count_bounds, expand_episodes, load_taxonomy

from .conftest import DATA, write
from .crafted import make_episodes

TAXONOMY = Taxonomy(
    {"knife": ("cutting tool",), "butter knife": ("cutting tool",), "cutting tool": ("tool",)}
)


def only_parent_required():
    """Slicing uses the knife in 15 of 30 episodes and the butter knife in the
    other 15: neither child is required, their parent is, in every episode."""
    rows = [
        ("slice", f"p{e % 5}", "s1", {"knife" if e % 2 else "butter knife": "110", "bread": "110"})
        for e in range(30)
    ]
    return make_episodes(rows, ["knife", "butter knife", "bread"])


def test_only_the_parent_is_required() -> None:
    episodes = expand_episodes(only_parent_required(), TAXONOMY)
    assert episodes.objects == ("knife", "butter knife", "bread", "cutting tool", "tool")
    kb = KnowledgeBase().fit(episodes)
    assert kb.label("slice", "knife").value == "optional"
    assert kb.label("slice", "butter knife").value == "optional"
    assert kb.label("slice", "cutting tool").value == "required"
    assert kb.label("slice", "tool").value == "required"
    summary = kb.pair("slice", "cutting tool")
    assert (summary.episodes, summary.involved, summary.in_hand) == (30, 30, 30)


def test_expansion_is_an_or_per_episode_and_criterion() -> None:
    base = make_episodes(
        [("slice", "", "", {"knife": "100", "butter knife": "010"}), ("slice", "", "", {})],
        ["knife", "butter knife"],
    )
    base.present[1, 1] = False
    out = expand_episodes(base, TAXONOMY)
    tool = out.objects.index("cutting tool")
    assert out.flags[0, tool].tolist() == [True, True, False]
    assert out.present[:, tool].tolist() == [True, True]
    assert not out.flags[1, tool].any()


def test_parent_absent_when_no_child_present() -> None:
    base = make_episodes([("slice", "", "", {"bread": "110"})], ["knife", "bread"])
    base.present[0, 0] = False
    out = expand_episodes(base, TAXONOMY)
    assert not out.present[0, out.objects.index("cutting tool")]
    assert KnowledgeBase().fit(out).pair("slice", "cutting tool").episodes == 0


def test_unrelated_taxonomy_changes_nothing() -> None:
    base = only_parent_required()
    assert expand_episodes(base, Taxonomy({"spoon": ("cutlery",)})) is base


def test_ancestors_and_descendants() -> None:
    assert TAXONOMY.ancestors("knife") == ("cutting tool", "tool")
    assert TAXONOMY.descendants("tool") == ("butter knife", "cutting tool", "knife")
    assert TAXONOMY.parent_classes == ("cutting tool", "tool")
    assert next(iter(TAXONOMY.links())) == ("butter knife", "cutting tool")


def test_cycle_is_refused() -> None:
    with pytest.raises(ParameterError, match="cycle"):
        Taxonomy({"a": ("b",), "b": ("a",)})


@pytest.mark.parametrize("name", ["taxonomy.csv", "taxonomy.ttl"])
def test_load_csv_and_turtle(name: str) -> None:
    taxonomy = load_taxonomy(DATA / name)
    assert taxonomy.ancestors("knife")[0] == "cutting tool"
    assert "butter knife" in taxonomy.descendants("cutting tool")


def test_bad_csv_names_file_and_line(tmp_path: Path) -> None:
    with pytest.raises(EpisodeFormatError, match=r"bad\.csv:3"):
        load_taxonomy(write(tmp_path / "bad.csv", "object,parent\nknife,tool\n,tool\n"))
    with pytest.raises(EpisodeFormatError, match="object,parent"):
        load_taxonomy(write(tmp_path / "cols.csv", "child,super\nknife,tool\n"))
    with pytest.raises(EpisodeFormatError, match="no such file"):
        load_taxonomy(tmp_path / "missing.csv")
    with pytest.raises(EpisodeFormatError, match="cannot parse"):
        load_taxonomy(write(tmp_path / "bad.ttl", "this is not turtle"))


def test_counts_give_only_bounds() -> None:
    counts = only_parent_required().counts()
    bounds = count_bounds(counts, TAXONOMY)
    p = bounds.parents.index("cutting tool")
    # the truth (30) lies within [max child, min(n, sum of children)]
    assert (int(bounds.lower[0, p]), int(bounds.upper[0, p]), int(bounds.episodes[0, p])) == (
        15,
        30,
        30,
    )
    counts.episodes[0, 0] -= 1
    assert count_bounds(counts, TAXONOMY).episodes[0, p] == -1
    assert np.all(bounds.lower <= bounds.upper)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.booleans(), st.booleans()), min_size=1, max_size=25))
def test_parent_counts_are_bounded_by_the_children(rows) -> None:
    objects = ["knife", "butter knife", "bread"]
    episodes = make_episodes(
        [
            ("slice", "", "", {o: "110" for o, used in zip(objects, row, strict=False) if used})
            for row in rows
        ],
        objects,
    )
    expanded = expand_episodes(episodes, TAXONOMY).counts()
    tool = expanded.objects.index("cutting tool")
    children = expanded.involved[0, :2]
    assert children.max() <= expanded.involved[0, tool] <= min(children.sum(), len(rows))
    bounds = count_bounds(episodes.counts(), TAXONOMY)
    p = bounds.parents.index("cutting tool")
    assert bounds.lower[0, p] <= expanded.involved[0, tool] <= bounds.upper[0, p]


def test_knowledge_base_taxonomy_parameter(tmp_path: Path) -> None:
    kb = KnowledgeBase(taxonomy=DATA / "taxonomy.csv").fit(only_parent_required())
    assert kb.label("slice", "cutting tool").value == "required"
    assert kb.taxonomy_ is not None and kb.get_params()["taxonomy"] == DATA / "taxonomy.csv"
    # queries at either level
    assert "cutting tool" in kb.objects_for("slice").with_label("required")
    assert kb.actions_for(["cutting tool"]).best == "slice"
    with pytest.raises(ParameterError, match="per-episode"):
        KnowledgeBase(taxonomy=TAXONOMY).fit(only_parent_required().counts())


def test_taxonomy_in_rdf(tmp_path: Path) -> None:
    from rdflib import Graph, URIRef
    from rdflib.namespace import RDFS

    from semkg.namespace import DEFAULT_KB_BASE, SEMKG
    from semkg.rdf import read_kb, write_kb

    kb = KnowledgeBase(taxonomy=TAXONOMY).fit(only_parent_required())
    path = write_kb(kb, tmp_path / "kb.ttl")
    graph = Graph().parse(path)
    knife, tool = URIRef(DEFAULT_KB_BASE + "Knife"), URIRef(DEFAULT_KB_BASE + "CuttingTool")
    assert (knife, RDFS.subClassOf, tool) in graph
    assert (tool, RDFS.subClassOf, SEMKG.Object) in graph
    node = URIRef(DEFAULT_KB_BASE + "Involvement_Slice_CuttingTool")
    assert (node, SEMKG.object, tool) in graph
    back = read_kb(path)
    assert back.equals(kb)
    assert back.taxonomy_ is not None
    assert back.taxonomy_.ancestors("knife") == ("cutting tool", "tool")
