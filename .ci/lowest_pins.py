"""Print the lowest supported versions of coop_qp's dependencies as pip constraints.

Every ``NAME>=X`` of ``[project] dependencies`` (and of the extras named on the command line)
becomes ``NAME==X``, so that ``pip install -c`` of the output installs the lower ends of
the ranges that pyproject.toml promises; CI runs the tests on them.

    python .ci/lowest_pins.py dev > lowest.txt
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"

# Constraints on indirect dependencies that the lowest versions need (none at present).
TRANSITIVE: list[str] = []
_REQ = re.compile(r"^\s*([A-Za-z0-9_.\-]+)(\[[^\]]*\])?\s*(.*)$")


def lowest(requirements: list[str]) -> dict[str, str]:
    """``{name: "name==X"}`` for every requirement with a lower bound ``>=X``."""
    out: dict[str, str] = {}
    for req in requirements:
        name, _, spec = _REQ.match(req).groups()  # type: ignore[union-attr]
        bound = re.search(r">=\s*([0-9][^,;\s]*)", spec)
        if bound:
            out[name.lower()] = f"{name}=={bound.group(1)}"
    return out


def main(extras: list[str]) -> None:
    project = tomllib.loads(PYPROJECT.read_text())["project"]
    pins = lowest(project["dependencies"])
    for extra in extras:
        for name, pin in lowest(project["optional-dependencies"][extra]).items():
            pins.setdefault(name, pin)
    print("\n".join([*(pins[k] for k in sorted(pins)), *TRANSITIVE]))


if __name__ == "__main__":
    main(sys.argv[1:])
