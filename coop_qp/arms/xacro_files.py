"""Expanding a ``.xacro`` robot description into URDF text, without ROS.

Most vendor description packages ship xacro macros (``ur_description``, ``franka_description``)
rather than URDF files. A robot definition may name one, with the xacro arguments it takes
(``xacro_args = { name = "ur5" }``, the ``name:=ur5`` of the ``xacro`` command line); it is
expanded with the ``xacrodoc`` package (the standalone ``xacro`` processor, no ROS needed).

``$(find PKG)`` resolves through the same package search path as ``package://`` URIs
(:func:`coop_qp.arms.packages.package_search_path`: the definition's ``package_dirs``,
``ROS_PACKAGE_PATH``, ``AMENT_PREFIX_PATH``'s ``share`` folders), first match wins.
``package://`` URIs are left in the text: :func:`coop_qp.arms.packages.prepare_urdf`
resolves them, as for a URDF.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from coop_qp.exceptions import OptionalDependencyError, RobotDefinitionError


def package_roots(search: tuple[Path, ...]) -> dict[str, Path]:
    """Every package of ``search`` by name: ``DIR/NAME`` for each folder ``DIR`` of it, or
    ``DIR`` itself when it is named ``NAME``; the first folder that has one wins (as
    :func:`coop_qp.arms.packages.resolve_uri`)."""
    roots: dict[str, Path] = {}
    for folder in search:
        with contextlib.suppress(OSError):  # a missing or unreadable folder holds none
            for child in sorted(folder.iterdir()):
                if child.is_dir():
                    roots.setdefault(child.name, child)
        if folder.is_dir():
            roots.setdefault(folder.name, folder)
    return roots


def expand_xacro(path: Path, args: dict[str, str], search: tuple[Path, ...], source: str) -> str:
    """The URDF text of xacro file ``path`` with arguments ``args``.

    Args:
        path: the ``.xacro`` file.
        args: xacro arguments (``<xacro:arg name=...>``) by name.
        search: the package search path for ``$(find PKG)``.
        source: the robot file, for messages.

    Raises:
        OptionalDependencyError: xacrodoc is not installed.
        RobotDefinitionError: the xacro cannot be expanded (an unknown package, a missing
            argument, bad XML); the message names the files and xacro's reason.
    """
    try:
        from xacrodoc import XacroDoc, packages
    except ImportError as exc:
        raise OptionalDependencyError(
            f"{source}: 'urdf' names the xacro file {path}; expanding it needs xacrodoc: "
            f'pip install "coop_qp[ros]"'
        ) from exc
    packages.reset()  # xacrodoc's finder is global: forget another robot's packages
    packages.update_package_cache({k: str(v) for k, v in package_roots(search).items()})
    try:
        doc = XacroDoc.from_file(str(path), subargs=dict(args), resolve_packages=False)
        return str(doc.to_urdf_string())
    except Exception as exc:  # xacro raises many types; this is the library boundary
        raise RobotDefinitionError(
            f"{source}: cannot expand xacro {path} with arguments {dict(args)} "
            f"({type(exc).__name__}: {exc}). Check 'xacro_args' and that every package it "
            f"finds is in 'package_dirs', ROS_PACKAGE_PATH or AMENT_PREFIX_PATH."
        ) from exc
