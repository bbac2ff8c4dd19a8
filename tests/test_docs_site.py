"""The documentation site builds without warnings, and the README's links land.

The build is the one CI runs (``python -m mkdocs build --strict``), into a
temporary folder; it needs the ``docs`` extra and is skipped without it.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import semkg

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, released as tomli
    import tomli as tomllib  # type: ignore[import-not-found,unused-ignore]

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"

needs_mkdocs = pytest.mark.skipif(
    importlib.util.find_spec("mkdocs") is None,
    reason="mkdocs is not installed (pip install '.[docs]')",
)

#: A Markdown link or image target: [text](target).
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
_HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$", re.MULTILINE)
_FENCE = re.compile(r"^```.*?^```[ \t]*$", re.DOTALL | re.MULTILINE)


def _config() -> dict[str, Any]:
    yaml = pytest.importorskip("yaml", reason="PyYAML (a dependency of mkdocs) is not installed")
    loaded: dict[str, Any] = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    return loaded


def _nav_pages(nav: Any) -> list[str]:
    """Every page file named in a mkdocs ``nav``, in order."""
    if isinstance(nav, str):
        return [nav]
    if isinstance(nav, list):
        return [page for item in nav for page in _nav_pages(item)]
    if isinstance(nav, dict):
        return [page for value in nav.values() for page in _nav_pages(value)]
    raise AssertionError(f"unexpected nav entry {nav!r}")


def _slug(heading: str) -> str:
    """The anchor Python-Markdown's toc gives a heading (its default slugify)."""
    text = re.sub(r"[`*_]|\[([^\]]*)\]\([^)]*\)", r"\1", heading)
    text = re.sub(r"[^\w\s-]", "", text).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def _anchors(page: Path) -> set[str]:
    text = _FENCE.sub("", page.read_text(encoding="utf-8"))
    return {_slug(h) for h in _HEADING.findall(text)}


def test_every_nav_page_exists_and_every_page_is_in_the_nav() -> None:
    pages = _nav_pages(_config()["nav"])
    assert len(pages) == len(set(pages)), "a page is listed twice in the nav"
    for page in pages:
        assert (DOCS / page).is_file(), f"mkdocs.yml nav names {page}, which is not in docs/"
    orphans = {p.name for p in DOCS.glob("*.md")} - set(pages)
    assert not orphans, f"pages not in the nav: {sorted(orphans)}"


def test_readme_links_resolve() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    targets = _LINK.findall(_FENCE.sub("", readme))
    into_docs = [t for t in targets if t.startswith("docs/")]
    assert into_docs, "the README links into no docs page"
    for target in targets:
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, mailto: ...
            continue
        path, _, anchor = target.partition("#")
        file = ROOT / path
        assert file.exists(), f"README links to {target}, and {path} does not exist"
        if anchor:
            assert anchor in _anchors(file), f"README links to {target}: no such heading"


def _readme_commands(page: Path = ROOT / "README.md") -> list[str]:
    """The lines of the bash blocks of *page* (the README by default)."""
    text = page.read_text(encoding="utf-8")
    blocks = re.findall(r"^```bash\n(.*?)^```", text, re.DOTALL | re.MULTILINE)
    return [line.strip() for block in blocks for line in block.splitlines() if line.strip()]


def test_readme_is_short() -> None:
    size = len((ROOT / "README.md").read_bytes())
    assert size < 10 * 1024, f"README.md is {size} bytes; move detail into docs/"


def test_readme_commands_match_the_project() -> None:
    """The two commands are in the README, ``.ci/run`` runs the test one, and
    every extra the README installs exists in pyproject.toml."""
    commands = _readme_commands()
    demo = [c for c in commands if c.startswith("python -m pip install") and "semkg demo" in c]
    tests = [c for c in commands if c.endswith("&& python -m pytest")]
    assert len(demo) == 1 and len(tests) == 1, "the README gives the two commands once each"
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert tests[0] in [line.strip() for line in ci], ".ci/run does not run the README's tests"
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    extras = set(project.get("optional-dependencies", {}))
    home = _readme_commands(DOCS / "index.md")
    for command in (demo[0], tests[0]):
        assert command in home, f"docs/index.md does not give the README's {command!r}"
    for command in commands:
        for wanted in re.findall(r"'\.\[([^\]]+)\]'", command):
            for extra in wanted.split(","):
                assert extra.strip() in extras, f"README installs unknown extra {extra!r}"


def test_the_slug_rule_matches_python_markdown() -> None:
    markdown = pytest.importorskip("markdown")
    html = markdown.markdown("## The `KnowledgeBase` in Python, (again)!", extensions=["toc"])
    assert f'id="{_slug("The `KnowledgeBase` in Python, (again)!")}"' in html


def test_cli_reference_names_every_command() -> None:
    spec = importlib.util.spec_from_file_location("semkg_docs_hooks", DOCS / "hooks.py")
    assert spec is not None and spec.loader is not None
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    from semkg.cli import COMMANDS

    page = hooks.on_page_markdown(f"# CLI\n\n{hooks.MARKER}\n", page=None, config=None, files=None)
    assert hooks.MARKER not in page
    for name in COMMANDS:
        assert f"\n## semkg {name}\n" in page, f"no section for semkg {name}"
        assert f"usage: semkg {name}" in page
    assert "### semkg query objects-for" in page
    assert hooks.on_page_markdown("# other\n", page=None, config=None, files=None) == "# other\n"


@needs_mkdocs
def test_site_builds_strictly(tmp_path: Path) -> None:
    site = tmp_path / "site"
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    for page in _nav_pages(_config()["nav"]):
        built = site / ("index.html" if page == "index.md" else f"{page[:-3]}/index.html")
        assert built.is_file(), f"{page} was not built"
    api = "".join(
        (site / page / "index.html").read_text(encoding="utf-8")
        for page in ("api", "api-rdf", "api-analysis")
    )
    for name in semkg.__all__:
        if name != "__version__":  # every public name has its entry, under its module
            where = f"{getattr(semkg, name).__module__}.{name}"
            assert f'id="{where}"' in api, f"the API reference has no entry for {where}"
    assert 'id="semkg.kb.KnowledgeBase.objects_for"' in api
    cli = (site / "cli" / "index.html").read_text(encoding="utf-8")
    assert "usage: semkg build" in cli
    assert not (site / "hooks.py").exists()
