"""Third-party strategies through Python entry points.

A distribution that declares, in its ``pyproject.toml``::

    [project.entry-points."coop_qp.allocators"]
    my_split = "my_package.split:MySplitAllocator"

makes ``my_split`` selectable wherever an allocator is named (task files, ``--allocator``,
``coop-qp compare``). The ``coop_qp.controllers`` group takes a
:class:`~coop_qp.controllers.registry.ControllerEntry`. Entry points are read once, when a
registry is first asked for a name, never as an import side effect of the package.
"""

from __future__ import annotations

import importlib.metadata as metadata
from collections.abc import Callable
from typing import Any

from coop_qp.exceptions import PluginError


def load_entry_points(group: str, check: Callable[[str, Any], Any]) -> dict[str, Any]:
    """Every entry point of ``group``, loaded and passed through ``check(name, obj)``.

    Raises:
        PluginError: an entry point fails to import or ``check`` rejects it; the message names
            the distribution, the entry point and what it points at.
    """
    out: dict[str, Any] = {}
    for ep in metadata.entry_points(group=group):
        dist = ep.dist.name if ep.dist is not None else "an installed package"
        try:
            obj = ep.load()
        except Exception as exc:  # noqa: BLE001 - any import failure of third-party code
            raise PluginError(
                f"the {group!r} entry point {ep.name!r} of {dist} ({ep.value}) cannot be loaded: "
                f"{type(exc).__name__}: {exc}. Fix or uninstall that package."
            ) from exc
        try:
            out[ep.name] = check(ep.name, obj)
        except (TypeError, ValueError) as exc:
            raise PluginError(
                f"the {group!r} entry point {ep.name!r} of {dist} ({ep.value}): {exc}"
            ) from exc
    return out
