"""Locate the URDFs and meshes installed by the ``example-robot-data`` package.

``example-robot-data`` 6 ships no Python module: its files live under the ``cmeel.prefix``
data prefix of the installed distribution. We find them through the distribution's file
list, never through a copied file.
"""

from __future__ import annotations

import functools
import importlib.metadata as metadata
import os
from pathlib import Path

from coop_qp.exceptions import RobotDataError


@functools.cache
def robots_directory() -> Path:
    """Return the ``robots/`` folder of the installed ``example-robot-data``.

    The environment variable ``EXAMPLE_ROBOT_DATA_ROBOTS`` overrides the lookup.
    """
    override = os.environ.get("EXAMPLE_ROBOT_DATA_ROBOTS")
    if override:
        path = Path(override)
        if not path.is_dir():
            raise RobotDataError(f"EXAMPLE_ROBOT_DATA_ROBOTS={override!r} is not a directory.")
        return path
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as exc:
        raise RobotDataError(
            "the package 'example-robot-data' is not installed: pip install example-robot-data"
        ) from exc
    for file in dist.files or ():
        parts = Path(file).parts
        if "example-robot-data" in parts and "robots" in parts:
            i = parts.index("example-robot-data")
            if i + 1 < len(parts) and parts[i + 1] == "robots":
                root = Path(str(dist.locate_file(Path(*parts[: i + 2]))))
                if root.is_dir():
                    return root
    raise RobotDataError(
        "found the 'example-robot-data' distribution but not its robots/ folder; reinstall it "
        "(pip install --force-reinstall example-robot-data) or set EXAMPLE_ROBOT_DATA_ROBOTS."
    )


def resolve_urdf(relative: str) -> Path:
    """Absolute path of a URDF given relative to example-robot-data's ``robots/`` folder."""
    path = robots_directory() / relative
    if not path.is_file():
        raise RobotDataError(f"example-robot-data has no file {relative!r} (looked for {path}).")
    return path
