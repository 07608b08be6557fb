"""docs/own_system.md, run as written: its files and commands, outside the checkout."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pandas as pd
import pytest

PAGE = Path(__file__).resolve().parent.parent / "docs" / "own_system.md"
#: A fenced block: its language, its title (the file it is) and its text.
BLOCK = re.compile(r'^```(\w+)(?: title="([^"]+)")?\n(.*?)^```$', re.S | re.M)


def page_blocks() -> list[tuple[str, str | None, str]]:
    return BLOCK.findall(PAGE.read_text())


def test_the_page_has_files_and_commands() -> None:
    blocks = page_blocks()
    files = [title for _, title, _ in blocks if title]
    assert {"conf/system/hovercraft.yaml", "conf/scenario/hovercraft_gap.yaml", "my_robots.py",
            "my_bounds.py"} <= set(files)
    assert sum(lang == "bash" for lang, _, _ in blocks) >= 5


@pytest.mark.slow
def test_the_own_system_page_runs_outside_the_checkout(non_editable_install) -> None:
    _, environment, work = non_editable_install
    work = work / "own_system"
    work.mkdir()
    for lang, title, text in page_blocks():
        if title:  # a file of the page: written where it says
            (work / title).parent.mkdir(parents=True, exist_ok=True)
            (work / title).write_text(text)
        elif lang == "bash":  # a command of the page: run as written
            run = subprocess.run(["bash", "-euo", "pipefail", "-c", text], cwd=work,
                                 env=environment, capture_output=True, text=True, timeout=1200)
            assert run.returncode == 0, f"{text}\n{run.stderr[-3000:]}"
    mc = pd.read_parquet(work / "runs" / "mc" / "runs.parquet").iloc[0]
    assert mc["n_trajectories"] == 100 and mc["system"] == "hovercraft"
    assert mc["safety_rate"] >= 0.95 and bool(mc["feasible"])
    assert (work / "runs" / "mc" / "recording.rrd").stat().st_size > 0
    assert (work / "runs" / "min_width" / "min_width.md").is_file()
    assert pd.read_parquet(work / "runs" / "class" / "runs.parquet").iloc[0]["system"] == \
        "hovercraft_class"
    bounds = set(pd.read_parquet(work / "runs" / "my_bound" / "summary.parquet")["bound"])
    assert {"liu", "liu_eps_half", "kohler"} <= bounds
