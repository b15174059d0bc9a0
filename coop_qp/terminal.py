"""What the command line prints, and how it ends.

- :func:`say` prints a line with its control characters escaped
  (:func:`coop_qp.text.terminal_text`) and, if the reader of the stream has gone away
  (``| head``), goes on silently: a long command still writes its files.
- :func:`sigterm_as_interrupt` makes SIGTERM (``kill``, a batch system's time limit) end the
  command as Ctrl-C does: the runs in flight are stopped, what finished is kept, exit 130.
- :func:`resume_hint` is the line that says how to resume an interrupted sweep or stress.
"""

from __future__ import annotations

import contextlib
import os
import shlex
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType
from typing import TextIO

from coop_qp.text import terminal_text


def silence(stream: TextIO) -> None:
    """Point ``stream``'s file descriptor at /dev/null so that later prints and the flush
    at exit do not fail once its reader has gone."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, stream.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def say(text: object, file: TextIO | None = None) -> None:
    """Print ``text`` (control characters escaped) to ``file`` (stdout); if its reader has
    gone away, go on silently."""
    stream = sys.stdout if file is None else file
    try:
        print(terminal_text(text), file=stream, flush=True)
    except BrokenPipeError:
        silence(stream)


def _raise_interrupt(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block SIGTERM raises :class:`KeyboardInterrupt` in the main thread, as
    Ctrl-C does; the previous handler is restored after it (no effect outside the main
    thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def resume_hint(store: object) -> str:
    """The message of an interrupted sweep or stress: where its runs are, how to resume."""
    command = shlex.join(["coop-qp", *sys.argv[1:]])
    return (
        f"coop-qp: interrupted; finished runs are in {terminal_text(store)}. To resume, run "
        f"the same command: {terminal_text(command)}"
    )
