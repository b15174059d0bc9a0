"""Text from files printed safely: control characters escaped, nothing else changed."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from coop_qp.text import safe_text, terminal_text

HOSTILE = [
    "\x1b[2J\x1b[H",  # clear the screen
    "\x1b]0;owned\x07",  # set the window title
    "\x1b]52;c;ZXZpbA==\x07",  # write the clipboard (OSC 52)
    "ok\rtask two_panda_box: status ok",  # overwrite the line
    "a\nforged line",
    "\u202eevil",  # right-to-left override
    "\x9b31m",  # C1 control sequence introducer
]


def test_escape_sequences_in_names_are_shown_not_obeyed():
    """Every hostile name becomes one printable line with its controls as escapes."""
    for name in HOSTILE:
        shown = safe_text(name)
        assert shown.isprintable() and "\n" not in shown, repr(shown)
    assert safe_text("\x1b]52;c;ZXZpbA==\x07") == "\\x1b]52;c;ZXZpbA==\\x07"
    assert safe_text("a\nb\tc") == "a\\x0ab\\x09c"
    assert safe_text("two_panda_box — 2 kg, µ 0.8") == "two_panda_box — 2 kg, µ 0.8"
    assert terminal_text("line 1\n\x1b[2Jline 2") == "line 1\n\\x1b[2Jline 2"


@settings(max_examples=200, deadline=None)
@given(st.text())
def test_safe_text_is_printable_and_keeps_printable_text(text):
    """Any text becomes printable with no line break; printable text is unchanged."""
    shown = safe_text(text)
    assert shown.isprintable()
    if text.isprintable():
        assert shown == text
    lines = terminal_text(text).split("\n")
    assert all(line.replace("\t", " ").isprintable() for line in lines)
