"""Short text and HTML views of results, for a terminal's ``repr`` and a notebook cell.

A :class:`~coop_qp.api.RunResult` holds the whole run log (tens of thousands of numbers), so
its dataclass ``repr`` would fill a screen. These views show what a reader looks for first:
the task, the strategy, the status and a few figures; the full data stays in the objects
(``result.metrics``, ``result.log.to_frame()``, ``compare_result.to_frame()``).
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

# (key in a metrics row, column title, scale, format)
_COLUMNS: tuple[tuple[str, str, float, str], ...] = (
    ("position_error_max_m", "pos max [mm]", 1e3, ".3g"),
    ("orientation_error_max_rad", "rot max [mrad]", 1e3, ".3g"),
    ("internal_force_rms_N", "f_int rms [N]", 1.0, ".3g"),
    ("peak_torque_ratio", "peak |tau|/limit", 1.0, ".3f"),
    ("saturated_ticks", "saturated ticks", 1.0, "d"),
    ("tick_time_median_us", "tick median [us]", 1.0, ".0f"),
)


def _number(value: Any, scale: float, fmt: str) -> str:
    if value is None or isinstance(value, str):
        return "-" if value is None else value
    if fmt == "d":
        return str(int(value))
    x = float(value) * scale
    return f"{x:{fmt}}" if math.isfinite(x) else str(x)


def shorten(text: str, limit: int = 80) -> str:
    """``text`` cut to ``limit`` characters, an ellipsis marking the cut."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def strategy_name(controller: str, allocator: str | None) -> str:
    """``controller/allocator``, or the controller alone when it has no allocator."""
    return f"{controller}/{allocator}" if allocator else controller


def key_figures(row: Mapping[str, Any]) -> str:
    """``pos max 0.020 mm, rot max 0.012 mrad, ...`` from a metrics row (``to_dict()``)."""
    parts = []
    for key, title, scale, fmt in _COLUMNS[:4]:
        if key in row:
            name, _, unit = title.partition(" [")
            unit = f" {unit[:-1]}" if unit else ""
            parts.append(f"{name} {_number(row[key], scale, fmt)}{unit}")
    return ", ".join(parts)


def html_table(
    headers: Sequence[str], rows: Iterable[Sequence[Any]], caption: str | None = None
) -> str:
    """A small HTML table (every cell escaped)."""
    out = ["<table>"]
    if caption:
        out.append(f"<caption style='text-align:left'>{html.escape(caption)}</caption>")
    out.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in headers) + "</tr>")
    for row in rows:
        out.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>")
    out.append("</table>")
    return "".join(out)


def metrics_rows_html(rows: Sequence[Mapping[str, Any]], caption: str) -> str:
    """One HTML row per run: strategy, controller, status and the key metrics."""
    headers = ["strategy", "controller", "status", *(c[1] for c in _COLUMNS)]
    body = []
    for r in rows:
        cells = [r.get("strategy", strategy_name(r["controller"], r.get("allocator")))]
        cells += [r.get("controller", ""), r.get("status", "")]
        if r.get("status") == "invalid":
            cells += [shorten(str(r.get("status_detail", "")), 120)] + [""] * (len(_COLUMNS) - 1)
        else:
            cells += [_number(r.get(k), s, f) for k, _, s, f in _COLUMNS]
        body.append(cells)
    return html_table(headers, body, caption)
