"""Text from files made safe to print: control characters escaped.

Names and descriptions come from task and robot files, which anyone may write. Printed raw,
an escape sequence in a task name can clear the terminal, set its title, write the
clipboard (OSC 52) or, with a carriage return or a line feed, forge lines of output. Every
such name is printed through :func:`safe_text`; whatever the command line prints goes
through :func:`terminal_text` as well, which keeps only the line breaks of the text itself.
"""

from __future__ import annotations

import unicodedata

# Besides the C0/C1 controls (category Cc): the line and paragraph separators, and the
# bidirectional overrides and isolates that reorder what a terminal shows.
_ALSO_UNSAFE = frozenset("\u2028\u2029\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069")


def _escape(c: str) -> str:
    code = ord(c)
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def _unsafe(c: str) -> bool:
    return unicodedata.category(c) == "Cc" or c in _ALSO_UNSAFE


def safe_text(text: object) -> str:
    """``str(text)`` with every control character (line breaks, tabs, ESC, BEL, DEL, C1,
    bidirectional overrides) written as a ``\\xNN`` / ``\\uNNNN`` escape: one printable line.
    """
    s = str(text)
    if s.isprintable() and not any(c in _ALSO_UNSAFE for c in s):
        return s
    return "".join(_escape(c) if _unsafe(c) else c for c in s)


def terminal_text(text: object) -> str:
    """Like :func:`safe_text`, but the line feeds and tabs of a multi-line message stay."""
    s = str(text)
    if s.isprintable() and not any(c in _ALSO_UNSAFE for c in s):
        return s
    return "".join(c if c in "\n\t" or not _unsafe(c) else _escape(c) for c in s)
