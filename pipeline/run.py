"""Hydra entry point: ``python -m pipeline.run [overrides]``.

Thin on purpose: compose and validate the config, call the task, hand results to the sinks.
Bad input exits with status 2 and one line on stderr naming the field and the allowed range.
"""

from __future__ import annotations

import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from pipeline import config
from pipeline.errors import ParameterError

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
_GROUPS = ("system", "noise", "bound", "experiment")


def _fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def check_group_choices(argv: list[str], conf_dir: Path = CONF_DIR) -> None:
    """Reject an unknown config-group option (``system=foo``) in one line, before Hydra.

    Hydra's own message for this spans many lines; sweep values (``bound=liu,kohler``) are
    checked one by one; sweep functions such as ``choice(...)`` are left to Hydra.
    """
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or key.lstrip("+") not in _GROUPS or "(" in value:
            continue
        group = key.lstrip("+")
        options = sorted(p.stem for p in (conf_dir / group).glob("*.yaml"))
        for choice in value.split(","):
            if choice not in options:
                _fail(str(ParameterError(group, choice, f"one of {', '.join(options)}")))


def run_tubes(cfg: config.RunConfig, out_dir: Path) -> None:
    """The tube comparison: Parquet tables, a figure and a short printed table."""
    from pipeline.report import plot_tube_comparison
    from pipeline.sinks.parquet import TUBE_SCHEMA, WIDTH_SCHEMA, write_table
    from pipeline.tube_comparison import compare

    result = compare(cfg)
    tubes_path = write_table(result.curves, out_dir / "tubes.parquet", TUBE_SCHEMA)
    widths_path = write_table(result.widths, out_dir / "widths.parquet", WIDTH_SCHEMA)
    figure = plot_tube_comparison(result.curves, result.widths, out_dir / "tubes.png",
                                  cfg.tubes.reference_width)
    print(f"{cfg.system.name}: T = {cfg.T}, δ = {cfg.delta:g}, {result.noise} "
          f"[{result.noise_source}], L = {result.L:.6g} [{result.lipschitz_source}]")
    header = f"{'bound':<14}{'trajectory':>11}{'guarantee':>10}{'r_T':>11}{'max r_t':>11}" \
             f"{'width':>11}  options"
    print(header)
    for name, tube in result.tubes.items():
        options = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                            for k, v in tube.params.items() if k in ("eps", "dt", "n_samples"))
        print(f"{name:<14}{'yes' if tube.trajectory_level else 'per-t':>11}"
              f"{'yes' if tube.guaranteed else 'no':>10}{tube.radii[-1]:>11.4g}"
              f"{tube.max_radius:>11.4g}{2 * tube.max_radius:>11.4g}  {options}")
    for path in (tubes_path, widths_path, figure):
        print(f"wrote {path}")


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> None:
    """Validate the composed config and run its task."""
    try:
        raw = OmegaConf.to_container(cfg, resolve=True)
        run_cfg = config.parse(raw)
        out_dir = Path(HydraConfig.get().runtime.output_dir)
        if run_cfg.task == "tubes":
            run_tubes(run_cfg, out_dir)
    except ParameterError as exc:
        _fail(str(exc))


def cli() -> None:
    """Console entry point (also ``python -m pipeline.run``)."""
    check_group_choices(sys.argv[1:])
    main()


if __name__ == "__main__":
    cli()
