"""Text from files made safe to print: control characters escaped.

Names and descriptions come from task and robot files, which anyone may write. Printed raw,
an escape sequence in a task name can clear the terminal, set its title, write the
clipboard (OSC 52) or, with a carriage return or a line feed, forge lines of output. Every
such name is printed through :func:`safe_text`; whatever the command line prints goes
through :func:`terminal_text` as well, which keeps only the line breaks of the text itself.
"""

from __future__ import annotations


def _escape(c: str) -> str:
    code = ord(c)
    if code < 0x100:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"


def safe_text(text: object) -> str:
    """``str(text)`` with every character that is not printable (line breaks, tabs, ESC,
    BEL, DEL, C1 controls, bidirectional overrides, unassigned code points) written as a
    ``\\xNN`` / ``\\uNNNN`` escape: one printable line."""
    s = str(text)
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() else _escape(c) for c in s)


def terminal_text(text: object) -> str:
    """Like :func:`safe_text`, but the line feeds and tabs of a multi-line message stay."""
    s = str(text)
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() or c in "\n\t" else _escape(c) for c in s)
