"""Hydra finds launchers only in the ``hydra_plugins`` namespace: this registers ours.

The launcher itself is :class:`pipeline.slurm.ResumableSlurmLauncher`; without the
``cluster`` extra (hydra-submitit-launcher) there is nothing to register.
"""

try:
    from pipeline.slurm import ResumableSlurmLauncher as _Launcher
except ImportError:  # hydra-submitit-launcher is not installed
    pass
else:

    class ResumableSlurmLauncher(_Launcher):
        """``hydra/launcher=slurm``: :class:`pipeline.slurm.ResumableSlurmLauncher`."""
