"""Meshcat is optional: import it only when a viewer is used, with a clear message if absent."""

from __future__ import annotations

import importlib
import warnings
from pathlib import Path
from types import ModuleType

from coop_qp.exceptions import OptionalDependencyError

INSTALL_HINT = 'pip install "coop_qp[viewer]" (or pip install meshcat)'


def require_meshcat(feature: str) -> ModuleType:
    """The ``meshcat`` module, or :class:`OptionalDependencyError` naming the ``[viewer]`` extra.

    Args:
        feature: what needs it, for the message (e.g. "the live viewer").
    """
    try:
        with warnings.catch_warnings():
            # meshcat 0.3 imports pyzmq's deprecated zmq.eventloop.ioloop; not ours to fix.
            warnings.filterwarnings("ignore", category=DeprecationWarning, module="meshcat")
            return importlib.import_module("meshcat")
    except ImportError as exc:
        raise OptionalDependencyError(
            f"{feature} needs the optional dependency 'meshcat', which is not installed. "
            f"Install it with: {INSTALL_HINT}"
        ) from exc


def viewer_javascript() -> str:
    """The meshcat viewer's JavaScript bundle (three.js included), as shipped by meshcat."""
    meshcat = require_meshcat("writing a replay page")
    path = Path(str(meshcat.__file__)).resolve().parent / "viewer" / "dist" / "main.min.js"
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise OptionalDependencyError(
            f"the installed meshcat has no viewer bundle at {path} ({exc}); reinstall it: "
            f"pip install --force-reinstall meshcat"
        ) from exc
