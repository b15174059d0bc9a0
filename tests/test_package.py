"""The package's top level: ``import coop_qp`` is cheap (the heavy libraries wait for the
first name that needs them) and every public name resolves."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import coop_qp

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("mujoco", "pinocchio", "numba", "scipy", "meshcat", "matplotlib", "proxsuite", "fcntl")


def _modules_after(code: str) -> set[str]:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, "-c", f"{code}\nimport sys\nprint(' '.join(sys.modules))"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        timeout=300,
    )
    return set(done.stdout.split())


def test_import_coop_qp_imports_no_heavy_library():
    """A fresh ``import coop_qp`` loads none of MuJoCo, Pinocchio, numba, SciPy, Meshcat,
    matplotlib, ProxSuite (nor fcntl, which Windows lacks); ``coop_qp.run`` loads them."""
    plain = _modules_after("import coop_qp")
    assert not plain & set(HEAVY), sorted(plain & set(HEAVY))
    used = _modules_after("import coop_qp\ncoop_qp.run")
    assert {"mujoco", "pinocchio"} <= used


@pytest.mark.parametrize("name", coop_qp.__all__)
def test_every_public_name_resolves(name):
    """Each name of ``__all__`` is reachable as an attribute and listed by ``dir``."""
    assert getattr(coop_qp, name) is not None
    assert name in dir(coop_qp)


def test_an_unknown_name_is_an_attribute_error():
    """A typo is the usual AttributeError, naming the attribute."""
    with pytest.raises(AttributeError, match="module 'coop_qp' has no attribute 'rnu'"):
        coop_qp.rnu  # noqa: B018
