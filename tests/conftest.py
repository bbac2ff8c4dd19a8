"""Shared fixtures (the thesis tables and small hand-made inputs) and the
``slow`` marker of the tests that dominate the suite's time.

``python -m pytest`` leaves the slow tests out (``-m "not slow"`` in
pyproject.toml); ``python -m pytest -m slow`` runs them, and ``.ci/run`` runs
both. A test is marked with ``@pytest.mark.slow`` or listed in :data:`SLOW`
below (a list kept here so that marking needs no edit of the test files); a listed name that
matches no test of a collected file is an error, so a rename cannot quietly
move a slow test back into the default run.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from semkg.data import thesis_episodes
from semkg.kb import KnowledgeBase

DATA = Path(__file__).parent / "data"

#: Test ids that take seconds each: reasoners (Java), fuzzing, notebooks, full
#: simulated studies, server reloads, pySHACL runs. A name without ``[`` covers
#: every parametrisation; one with ``[`` every id it begins.
SLOW: dict[str, str] = {
    "tests/test_readme_blocks.py::test_python_block_runs[docs/recordings.md:": "full study",
    "tests/test_docs_site.py::test_site_builds_strictly": "mkdocs (CI builds the site)",
    "tests/test_rdf.py::test_writing_streams": "a 10,000-pair KB under tracemalloc",
    "tests/test_serve.py::test_restart_opens_the_kept_store": "server restarts",
    "tests/test_validate.py::test_hand_broken_node_is_named": "pySHACL per case",
    "tests/test_hostile.py::test_fuzz_guard_never_lets_service_through": "fuzzing",
    "tests/test_hostile.py::test_a_long_query_is_judged_in_a_worker_while_others_are_served": (
        "server"
    ),
    "tests/test_hostile.py::test_guard_cache_is_bounded_in_bytes": "server",
    "tests/test_serve.py::test_reload_is_atomic": "server reloads",
    "tests/test_serve.py::test_reload_keeps_the_old_kb_on_a_bad_file": "server reloads",
    "tests/test_serve.py::test_openapi_finds_no_server_error": "schemathesis",
    "tests/test_trust_kb.py::test_reload_keeps_the_old_kb_when_the_new_one_is_tampered": "server",
    "tests/test_trust_kb.py::test_serve_trust_serves_a_tampered_kb": "server",
    "tests/test_trust_kb.py::test_many_problems_are_capped_in_the_table_but_all_in_json": "CLI",
    "tests/test_trust_kb.py::test_tampered_kb_is_refused_and_named": "one CLI run per case",
    "tests/test_trust_kb.py::test_broken_kb_is_one_clean_line": "one CLI run per case",
    "tests/test_trust_tables.py::test_fuzz_table_readers_raise_only_semkg_errors": "fuzzing",
    "tests/test_w3c_protocol.py::test_any_rdf_reload_swaps_the_dataset": "server reloads",
    "tests/test_simulate.py::test_kb_of_simulated_study_versus_fig_4_7": "full study",
    "tests/test_notebook.py::test_notebook_runs": "notebook kernel",
    "tests/test_interop_owl.py::test_hermit_answers_the_cutting_question_as_a_dl_query": "HermiT",
    "tests/test_interop_owl.py::test_both_reasoners_find_the_export_consistent_with_real_dul": (
        "HermiT and Pellet"
    ),
    "tests/test_export.py::test_hermit_finds_the_export_consistent_and_classifies_a_query_class": (
        "HermiT"
    ),
    "tests/test_rdf_roundtrip.py::test_engines_agree_with_the_api_on_random_kbs": "hypothesis",
    "tests/test_validate.py::test_cli_exit_codes_and_report": "pySHACL",
    "tests/test_validate.py::test_written_kbs_conform": "pySHACL",
    "tests/test_validate.py::test_other_settings_conform": "pySHACL",
    "tests/test_ingest_pipeline.py::test_corrupt_bag_keep_going": "bags",
    "tests/test_ingest_pipeline.py::test_accuracy_on_unseen_seed": "full study",
    "tests/test_ingest_pipeline.py::test_dask_cluster_equals_single_process": "dask cluster",
    "tests/test_ingest_pipeline.py::test_local_workers_equal_single_process": "worker processes",
    "tests/test_ingest_rigs.py::test_hard_cases_precision_and_recall": "hard-case bags",
}


@pytest.hookimpl(tryfirst=True)  # before -m selects on the markers
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark the tests of :data:`SLOW`; refuse a name whose module has no such test."""
    modules: dict[str, object] = {}
    for item in items:
        if isinstance(item, pytest.Function):
            modules.setdefault(item.nodeid.split("::", 1)[0], item.module)
        name = item.nodeid.split("[", 1)[0]
        listed = name in SLOW or any("[" in n and item.nodeid.startswith(n) for n in SLOW)
        if listed:
            item.add_marker(pytest.mark.slow)
    stale = sorted(
        name
        for name in SLOW
        if (path := name.split("::", 1)[0]) in modules
        and not hasattr(modules[path], name.split("::", 1)[1].split("[", 1)[0])
    )
    if stale:
        raise pytest.UsageError(f"tests/conftest.py: SLOW names no test: {', '.join(stale)}")


#: The data folder beside the clone (``../shared/data``, present in CI); tests
#: on the large extracts skip when it is absent.
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.fixture(scope="session", autouse=True)
def _private_store_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Servers started by the tests keep their stores in the run's temporary folder,
    not in the user's cache (the default of ``semkg serve --store-cache``)."""
    before = os.environ.get("SEMKG_CACHE_DIR")
    os.environ["SEMKG_CACHE_DIR"] = str(tmp_path_factory.mktemp("semkg-stores"))
    yield
    if before is None:
        os.environ.pop("SEMKG_CACHE_DIR", None)
    else:
        os.environ["SEMKG_CACHE_DIR"] = before


@pytest.fixture(scope="session")
def fig4_6() -> Path:
    """Thesis Fig. 4.6 as a counts table."""
    return DATA / "fig4_6_counts.csv"


@pytest.fixture(scope="session")
def fig4_7() -> Path:
    """Thesis Fig. 4.7: the labels its rule gives."""
    return DATA / "fig4_7_labels.csv"


@pytest.fixture(scope="session")
def thesis_kb() -> KnowledgeBase:
    """The bayes KB of the embedded thesis study under the thesis's flat
    prior (the figures the README discusses); the hierarchical default has
    tests of its own."""
    return KnowledgeBase(prior="uniform").fit(thesis_episodes())


def write(path: Path, text: str) -> Path:
    """Write *text* (dedented by the caller) and return the path."""
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def dask_client() -> Iterator[object]:
    """A dask client of a ``LocalCluster`` of two thread workers on 127.0.0.1,
    for the module; tests without the ``distributed`` extra are skipped."""
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2,
            processes=False,
            host="127.0.0.1",
            protocol="tcp",
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield client
