"""The documentation site: ``mkdocs build --strict`` of mkdocs.yml builds every page of docs/,
with the API reference generated from the docstrings, and fails on a broken link or anchor and
on a page left out of the navigation; the README's "Read next" table links every page."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mkdocs", reason="pip install -e '.[test]' (mkdocs, mkdocstrings[python])")
pytest.importorskip("mkdocstrings", reason="pip install -e '.[test]' (mkdocs, mkdocstrings[python])")
yaml = pytest.importorskip("yaml")

ROOT = Path(__file__).resolve().parents[2]


def build(config: Path, site: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file",
                           str(config), "--site-dir", str(site)],
                          cwd=config.parent, capture_output=True, text=True, timeout=120)


def nav_pages(config: Path) -> list[str]:
    """The pages of the config's nav, in its order (its entries are {title: page})."""
    class Loader(yaml.SafeLoader):
        pass

    # mkdocs.yml may hold !!python/name tags (plugins' options); the nav needs none of them
    Loader.add_multi_constructor("tag:yaml.org,2002:python/", lambda loader, suffix, node: None)
    nav = yaml.load(config.read_text(), Loader=Loader)["nav"]
    return [page for entry in nav for page in entry.values()]


def copy_of_the_site_sources(folder: Path) -> Path:
    """mkdocs.yml and docs/ copied into ``folder``, the packages the reference reads linked."""
    shutil.copy(ROOT / "mkdocs.yml", folder / "mkdocs.yml")
    shutil.copytree(ROOT / "docs", folder / "docs")
    for package in ("orchestration", "fmus"):
        (folder / package).symlink_to(ROOT / package)
    return folder / "mkdocs.yml"


def test_the_site_builds_strictly_with_every_page_and_the_api_reference(tmp_path):
    done = build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert done.returncode == 0, done.stderr
    assert "WARNING" not in done.stderr, done.stderr
    pages = sorted(p.name for p in (ROOT / "docs").glob("*.md"))
    assert sorted(nav_pages(ROOT / "mkdocs.yml")) == pages
    for page in pages:
        built = tmp_path / "site" / ("index.html" if page == "index.md" else f"{page[:-3]}/index.html")
        assert built.is_file(), page
    # the reference holds every public name of orchestration, from its docstrings
    import orchestration

    reference = (tmp_path / "site" / "reference" / "index.html").read_text()
    for name in orchestration.__all__:
        assert f'id="orchestration.{name}"' in reference, name
    assert "the system description" in reference.lower()  # a docstring's words: not a stub


@pytest.mark.parametrize("damage, words", [
    ("[the numerics](numerics.md#no-such-section)", "does not contain an anchor '#no-such-section'"),
    ("[a page](no-such-page.md)", "no-such-page.md"),
    ("[a file of the repository](../no/such/file.md)", "../no/such/file.md"),
])
def test_a_broken_link_fails_the_build_naming_it(tmp_path, damage, words):
    config = copy_of_the_site_sources(tmp_path)
    page = tmp_path / "docs" / "index.md"
    page.write_text(page.read_text() + f"\n{damage}\n")
    done = build(config, tmp_path / "site")
    assert done.returncode != 0
    assert words in done.stderr, done.stderr


def test_a_page_left_out_of_the_nav_fails_the_build(tmp_path):
    config = copy_of_the_site_sources(tmp_path)
    (tmp_path / "docs" / "orphan.md").write_text("# Orphan\n\nNo page links here.\n")
    done = build(config, tmp_path / "site")
    assert done.returncode != 0
    assert "orphan.md" in done.stderr, done.stderr


def test_the_readme_links_every_page_of_the_site():
    readme = (ROOT / "README.md").read_text()
    linked = set(re.findall(r"\]\(docs/([\w-]+\.md)\)", readme))
    assert set(nav_pages(ROOT / "mkdocs.yml")) - {"index.md"} <= linked, "pages the README does not link"
