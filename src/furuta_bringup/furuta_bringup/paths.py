"""Where the parameter files and scenarios are: a ROS install's share/ or the repository."""
from __future__ import annotations

import os
from pathlib import Path


def _share(sub: str) -> Path | None:
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return None
    try:
        path = Path(get_package_share_directory("furuta_bringup")) / sub
    except (PackageNotFoundError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
        return None
    return path if path.is_dir() else None


def _repo(sub: str) -> Path:
    return Path(__file__).resolve().parents[3] / sub


def params_dir() -> Path:
    """The folder of the parameter YAML ($FURUTA_PARAMS_DIR overrides)."""
    env = os.environ.get("FURUTA_PARAMS_DIR")
    return Path(env) if env else (_share("params") or _repo("params"))


def scenarios_dir() -> Path:
    """The folder of the built-in scenarios ($FURUTA_SCENARIOS_DIR overrides)."""
    env = os.environ.get("FURUTA_SCENARIOS_DIR")
    return Path(env) if env else (_share("scenarios") or _repo("scenarios"))
