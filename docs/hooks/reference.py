"""mkdocs hook: the task-file reference in tasks.md is regenerated from the code at build time."""

from __future__ import annotations

from typing import Any

from coop_qp.scenario.reference import BEGIN, markdown, replace_block


def on_page_markdown(text: str, page: Any, **_: Any) -> str:
    """Replace the generated block of a page that has one by the current reference."""
    return replace_block(text, markdown()) if BEGIN in text else text
