"""Sampled Lipschitz estimates of the paper's systems as a markdown table.

``python -m pipeline.lipschitz_report [--out FILE] [--samples N] [--seed S]`` samples each
system over the state box of its ``conf/system/*.yaml`` and over all inputs in U.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from pipeline import lipschitz
from pipeline.config import build_system, parse_system

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"


def _fmt(values) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in values) + "]"


def report(systems: tuple[str, ...] = ("unicycle", "quadrotor"), n_samples: int = 20_000,
           seed: int = 0) -> str:
    """Markdown table of :func:`pipeline.lipschitz.estimate` for each system."""
    lines = [
        "| system | state box (low .. high) | samples (states × inputs) | sampled max ‖∂f/∂x‖₂ "
        "| median / q99 ‖∂f/∂x‖₂ | max / median spectral radius | paper's L |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in systems:
        cfg = parse_system(OmegaConf.to_container(OmegaConf.load(CONF_DIR / "system" /
                                                                 f"{name}.yaml")))
        system = build_system(cfg)
        boxes = [(cfg.lipschitz_low, cfg.lipschitz_high)]
        if name == "unicycle":  # also the box with the goal in it, to show the singularity
            boxes.append(((-0.5, -0.5, -np.pi), cfg.lipschitz_high))
        for low, high in boxes:
            est = lipschitz.estimate(system, low, high, n_samples=n_samples, seed=seed)
            q = est.norm_quantiles
            lines.append(
                f"| {name} | {_fmt(low)} .. {_fmt(high)} | {est.n_states} × "
                f"{est.n_inputs_per_state} | {est.max_norm:.4f} | {q['q50']:.4f} / "
                f"{q['q99']:.4f} | {est.max_spectral_radius:.4f} / "
                f"{est.median_spectral_radius:.4f} | {system.paper_lipschitz} |"
            )
    lines.append("")
    lines.append("A sampled maximum is a lower bound on the supremum of ‖∂f/∂x‖₂ over the box, "
                 "not a certified Lipschitz constant.")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="markdown file to write (default: print)")
    parser.add_argument("--samples", type=int, default=20_000, help="random states per box")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    text = report(n_samples=args.samples, seed=args.seed)
    print(text, end="")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
