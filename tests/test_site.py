"""The documentation site's assembly: links rewritten to the site's copies, none lost."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from pipeline.report import site

ROOT = Path(__file__).resolve().parents[1]
PATHS = {"README.md": "index.md", "docs/mpc.md": "mpc.md",
         "results/paper/claims.md": "results/claims.md"}
ASSETS = {"docs/img/a.png": "img/a.png"}


def test_links_point_at_the_site_copies_with_their_anchors():
    text = "[mpc](docs/mpc.md#the-gap) ![fig](docs/img/a.png) [t](results/paper/claims.md)"
    out = site.rewrite_links(text, "README.md", "index.md", PATHS, ASSETS)
    assert out == "[mpc](mpc.md#the-gap) ![fig](img/a.png) [t](results/claims.md)"


def test_links_from_a_nested_page_are_relative_to_it():
    out = site.rewrite_links("[home](../../README.md) [mpc](../../docs/mpc.md)",
                             "results/paper/claims.md", "results/claims.md", PATHS, ASSETS)
    assert out == "[home](../index.md) [mpc](../mpc.md)"


def test_external_links_and_anchors_are_left_alone():
    text = "[a](https://example.org/x.md) [b](#local) [c](mailto:x@y.z)"
    assert site.rewrite_links(text, "docs/mpc.md", "mpc.md", PATHS, ASSETS) == text


def test_a_link_the_site_does_not_carry_is_an_error_naming_page_and_link():
    with pytest.raises(site.SiteError, match=r"docs/mpc\.md links to \.\./conf/x\.yaml"):
        site.rewrite_links("[cfg](../conf/x.yaml)", "docs/mpc.md", "mpc.md", PATHS, ASSETS)


def test_every_guide_page_and_committed_table_is_on_the_site_and_in_the_nav():
    guide = {f"docs/{page.name}" for page in (ROOT / "docs").glob("*.md")}
    assert guide <= set(site.GUIDE_PAGES), "a docs/*.md page is missing from GUIDE_PAGES"
    for page in site.RESULT_PAGES.values():
        assert (ROOT / page.source).is_file(), f"{page.source} is not committed"

    def pages(entries):
        for entry in entries:
            for value in entry.values() if isinstance(entry, dict) else [entry]:
                yield from pages(value) if isinstance(value, list) else [value]

    # the nav is plain YAML; the toc's slugify is a python tag, which safe_load refuses
    class Loader(yaml.SafeLoader):
        pass

    Loader.add_multi_constructor("tag:yaml.org,2002:python/", lambda *_: None)
    nav = set(pages(yaml.load((ROOT / "mkdocs.yml").read_text(), Loader=Loader)["nav"]))
    expected = set(site.GUIDE_PAGES.values()) | set(site.RESULT_PAGES) | set(site.API_PAGES)
    assert nav == expected


def test_assemble_writes_every_page_and_image(tmp_path):
    written = site.assemble(ROOT, tmp_path / "src")
    names = {path.relative_to(tmp_path / "src").as_posix() for path in written}
    assert names == (set(site.GUIDE_PAGES.values()) | set(site.RESULT_PAGES)
                     | set(site.API_PAGES))
    assert (tmp_path / "src" / "img" / "min_width.png").is_file()
    assert "::: pipeline.tubes" in (tmp_path / "src" / "api" / "tubes.md").read_text()
