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


def _key(version: str) -> tuple[int, ...]:
    return tuple(int(n) for n in re.findall(r"\d+", version))


def lowest(requirements: list[str], pins: dict[str, tuple[str, str]]) -> None:
    """Add ``name: (name, X)`` to ``pins`` for every requirement with a lower bound ``>=X``;
    a name required twice (the core and an extra) keeps the higher bound."""
    for req in requirements:
        name, _, spec = _REQ.match(req).groups()  # type: ignore[union-attr]
        bound = re.search(r">=\s*([0-9][^,;\s]*)", spec)
        if bound:
            old = pins.get(name.lower())
            if old is None or _key(bound.group(1)) > _key(old[1]):
                pins[name.lower()] = (name, bound.group(1))


def main(extras: list[str]) -> None:
    project = tomllib.loads(PYPROJECT.read_text())["project"]
    pins: dict[str, tuple[str, str]] = {}
    lowest(project["dependencies"], pins)
    for extra in extras:
        lowest(project["optional-dependencies"][extra], pins)
    lines = [f"{name}=={version}" for name, version in (pins[k] for k in sorted(pins))]
    print("\n".join([*lines, *TRANSITIVE]))


if __name__ == "__main__":
    main(sys.argv[1:])
