"""The data shipped inside the package: robot model, repertoire motions, configs, servo map.

Everything is found through :mod:`importlib.resources`, so an installed wheel finds it exactly as
the source tree does (the repository's top-level ``assets`` and ``configs`` are symlinks to
``mjx_imitation/assets`` and ``mjx_imitation/configs``). The files are returned as file-system
paths because MuJoCo's XML parser and the motion directory's glob need real files; a wheel is
installed unpacked, so that always holds.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["path", "robot_xml", "motions_dir", "configs_dir", "servo_map", "config_names", "config"]


def path(*parts: str) -> Path:
    """A packaged file or folder, e.g. ``path("assets", "robot.xml")``, as a file-system path."""
    p = resources.files("mjx_imitation").joinpath(*parts)
    if not isinstance(p, Path):
        raise RuntimeError(f"mjx_imitation is imported from an archive ({p!r}); install it unpacked "
                           "(pip install) so that MuJoCo can read its model files")
    return p


def robot_xml() -> Path:
    """The robot's MJCF model (assets/robot.xml)."""
    return path("assets", "robot.xml")


def motions_dir() -> Path:
    """The repertoire's via-point files (assets/motions/*.yaml)."""
    return path("assets", "motions")


def configs_dir() -> Path:
    """The training configs (paper.yaml, quick.yaml), physics.yaml and servo_map.yaml."""
    return path("configs")


def servo_map() -> Path:
    """The project robot's servo map (configs/servo_map.yaml), the default of ``export``."""
    return path("configs", "servo_map.yaml")


def config_names() -> list[str]:
    """Names of the packaged training configs, e.g. ["paper", "quick"] (not physics/servo_map)."""
    return sorted(p.stem for p in configs_dir().glob("*.yaml") if p.stem not in ("physics", "servo_map"))


def config(name: str) -> Path | None:
    """The packaged training config called ``name`` ("quick" -> configs/quick.yaml), or None."""
    return configs_dir() / f"{name}.yaml" if name in config_names() else None
