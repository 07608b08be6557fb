"""Assemble the documentation site's sources: the README, the user guide, the committed result
tables and the API reference pages, in the layout of ``mkdocs.yml``.

The Markdown files stay written for reading on the repository host (``docs/mpc.md`` links to
``../README.md``, the README to ``docs/mpc.md``), so this module copies them into one flat
``docs_dir`` and rewrites every relative link to the copy it points at. A link to a repository
file that the site does not carry is an error naming the page and the link: mkdocs' own strict
check would only say "not found". ``make docs`` runs this, then ``mkdocs build --strict``.

    python -m pipeline.report.site --out build/site-src
"""

from __future__ import annotations

import argparse
import posixpath
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

__all__ = ["API_PAGES", "GUIDE_PAGES", "RESULT_PAGES", "SiteError", "assemble", "rewrite_links"]

#: The user guide: repository path -> site path.
GUIDE_PAGES: dict[str, str] = {
    "README.md": "index.md",
    "docs/usage.md": "usage.md",
    "docs/own_system.md": "own_system.md",
    "docs/mpc.md": "mpc.md",
    "docs/bounds.md": "bounds.md",
    "docs/robots.md": "robots.md",
    "docs/claims.md": "claims.md",
    "docs/benchmarks.md": "benchmarks.md",
    "docs/reproduce.md": "reproduce.md",
}


@dataclass(frozen=True)
class ResultPage:
    """A committed table shown as a page: its title and the command that regenerates it."""

    source: str
    title: str
    command: str


#: The committed tables: site path -> where they come from.
RESULT_PAGES: dict[str, ResultPage] = {
    "results/claims.md": ResultPage("results/paper/claims.md", "Claims (make reproduce)",
                                    "make reproduce"),
    "results/claims_full.md": ResultPage("results/paper/claims_full.md",
                                         "Claims at paper scale", "make reproduce-full"),
    "results/min_width.md": ResultPage("results/paper/min_width.md", "Narrowest gap",
                                       "make reproduce"),
    "results/min_width_lookahead.md": ResultPage("results/paper/min_width_lookahead.md",
                                                 "Narrowest gap, look-ahead unicycle",
                                                 "make reproduce"),
    "results/certificates.md": ResultPage("results/certificates.md", "Certified Lipschitz bounds",
                                          "make certificates"),
    "results/robots.md": ResultPage("results/robots.md", "Ordinary robots", "make robots"),
    "results/bench.md": ResultPage("results/bench/bench.md", "Step times", "make bench"),
    "results/scaling.md": ResultPage("results/bench/scaling.md", "Monte Carlo scaling",
                                     "make bench-scaling"),
    "results/agreement.md": ResultPage("results/bench/agreement.md", "Backend agreement",
                                       "make bench-agreement"),
}

#: The API reference: site path -> (title, the modules it renders).
API_PAGES: dict[str, tuple[str, tuple[str, ...]]] = {
    "api/tubes.md": ("Tubes", ("pipeline.tubes",)),
    "api/bounds.md": ("Bounds", ("pipeline.bounds",)),
    "api/systems.md": ("Systems", ("pipeline.systems.base", "pipeline.systems.declared.system")),
    "api/certify.md": ("Certificates", ("pipeline.certify", "pipeline.synthesis")),
    "api/scenarios.md": ("Scenarios and terminal sets",
                         ("pipeline.scenarios", "pipeline.terminal")),
    "api/mpc.md": ("MPC protocols and settings", ("pipeline.mpc.base", "pipeline.mpc.settings")),
    "api/montecarlo.md": ("Monte Carlo", ("pipeline.sim.montecarlo",)),
    "api/tables.md": ("Result tables", ("pipeline.sinks.parquet",)),
    "api/errors.md": ("Errors", ("pipeline.errors",)),
}

# [text](target) and ![alt](target); the target ends at whitespace or ')'.
_LINK = re.compile(r"(!?\[[^\]]*\]\()([^)\s]+)(\))")
_EXTERNAL = re.compile(r"^(?:[a-z][a-z0-9+.-]*:|#|/)", re.IGNORECASE)


class SiteError(ValueError):
    """A page links to a repository file the site does not carry."""


def _site_paths() -> dict[str, str]:
    paths = dict(GUIDE_PAGES)
    paths.update({page.source: site for site, page in RESULT_PAGES.items()})
    return paths


def rewrite_links(text: str, source: str, site: str, paths: dict[str, str],
                  assets: dict[str, str]) -> str:
    """Point every relative link of one page at the site's copy of its target.

    Parameters
    ----------
    text
        The page's Markdown.
    source, site
        The page's repository path and its path in the site.
    paths
        Repository path -> site path of every page.
    assets
        Repository path -> site path of every copied image.

    Returns
    -------
    str
        The Markdown with its relative links rewritten; external links and anchors unchanged.

    Raises
    ------
    SiteError
        If a link points at a repository file the site has no copy of.
    """
    broken: list[str] = []

    def replace(match: re.Match[str]) -> str:
        target = match.group(2)
        if _EXTERNAL.match(target):
            return match.group(0)
        path, _, anchor = target.partition("#")
        resolved = posixpath.normpath(posixpath.join(posixpath.dirname(source), path))
        copy = paths.get(resolved) or assets.get(resolved)
        if copy is None:
            broken.append(target)
            return match.group(0)
        relative = posixpath.relpath(copy, posixpath.dirname(site) or ".")
        return f"{match.group(1)}{relative}{'#' + anchor if anchor else ''}{match.group(3)}"

    rewritten = _LINK.sub(replace, text)
    if broken:
        raise SiteError(f"{source} links to {', '.join(broken)}, which the documentation site "
                        "does not carry (pipeline/report/site.py lists its pages and images)")
    return rewritten


def _result_page(page: ResultPage, table: str) -> str:
    # The committed tables mostly start with their own H1; the site's title goes above it
    # only when they do not, so that each page has one.
    body = table if table.lstrip().startswith("# ") else f"# {page.title}\n\n{table}"
    note = (f"\n\n---\n\nThis page is the committed `{page.source}`, written by "
            f"`{page.command}`.\n")
    return body.rstrip() + note


def _api_page(title: str, modules: tuple[str, ...]) -> str:
    blocks = "\n\n".join(f"::: {module}" for module in modules)
    return f"# {title}\n\n{blocks}\n"


def assemble(root: Path, out: Path) -> list[Path]:
    """Write the site's sources under ``out`` from the checkout at ``root``.

    Parameters
    ----------
    root
        The repository checkout.
    out
        The mkdocs ``docs_dir``; it is emptied first.

    Returns
    -------
    list of Path
        The pages written.
    """
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    assets = {f"docs/img/{image.name}": f"img/{image.name}"
              for image in sorted((root / "docs" / "img").glob("*.png"))}
    for source, site in assets.items():
        (out / site).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(root / source, out / site)
    paths = _site_paths()
    written: list[Path] = []

    def write(site: str, text: str) -> None:
        target = out / site
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text, encoding="utf-8")
        written.append(target)

    for source, site in GUIDE_PAGES.items():
        text = (root / source).read_text(encoding="utf-8")
        write(site, rewrite_links(text, source, site, paths, assets))
    for site, page in RESULT_PAGES.items():
        table = (root / page.source).read_text(encoding="utf-8")
        write(site, _result_page(page, rewrite_links(table, page.source, site, paths, assets)))
    for site, (title, modules) in API_PAGES.items():
        write(site, _api_page(title, modules))
    return written


def main(argv: list[str] | None = None) -> None:
    """Command line: ``python -m pipeline.report.site --out DIR`` (see the module doc)."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path.cwd(), help="the repository checkout")
    parser.add_argument("--out", type=Path, default=Path("build/site-src"),
                        help="the mkdocs docs_dir to write")
    args = parser.parse_args(argv)
    pages = assemble(args.root, args.out)
    print(f"{len(pages)} pages in {args.out}")


if __name__ == "__main__":
    main()
