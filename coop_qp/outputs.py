"""Writing output files so that nothing is lost: checked before a run, replaced atomically.

Every file coop_qp writes (metrics JSON, run logs, HTML replays, plots, sweep stores that are
rewritten) goes to a temporary file in the same folder and is renamed into place with
:func:`os.replace`, so a crash or Ctrl-C leaves either the old file or the new one, never half
of one. What is at the path is respected:

- a symbolic link is followed: its target is replaced (atomically, in the target's folder),
  the link stays a link;
- a device or a FIFO (``/dev/null``, ``/dev/stdout``, a named pipe) is not a file to replace:
  the output is written into it (through a temporary file elsewhere, so that writers that
  need a path, such as NumPy and Matplotlib, work);
- :func:`check_distinct` refuses an output that is an input of the same command (the task
  file, the run log replayed, the store) or another output, with a message naming both.

:func:`check_output_path` is called before a long run, so a bad path is reported before the
simulation, not after it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import stat
import sys
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import BinaryIO

from coop_qp.exceptions import OutputPathError


def resolve_target(path: str | Path) -> Path:
    """The file that writing ``path`` changes: ``path`` itself, or the end of its links."""
    p = Path(path).expanduser()
    if p.is_symlink():
        try:
            return Path(os.path.realpath(p, strict=False))
        except (OSError, RuntimeError):  # a loop of links
            return p
    return p


def is_stream(path: str | Path) -> bool:
    """True when ``path`` exists and is not a regular file or folder (a device, a FIFO, a
    socket): an output there is written into it, never renamed onto it."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def check_output_path(path: str | Path, what: str = "output", folder: bool = False) -> Path:
    """Check that ``path`` can be written (creating its parent folders); return it.

    A symbolic link is checked at its target; a device or FIFO is accepted as it is (the
    output is written into it).

    Args:
        path: the file (or, with ``folder``, the folder) to be written.
        what: what it is, for the message (e.g. ``"--json"``).
        folder: ``path`` is a folder that will receive files.

    Raises:
        OutputPathError: the path is empty, a folder where a file is expected (or the
            reverse), a loop of links, lies under a file, or cannot be written; the message
            names the path and the fix.
    """
    if not str(path).strip():
        raise OutputPathError(path, what, "is empty; give a file name")
    given = Path(path).expanduser()
    if given.is_symlink():
        try:
            os.path.realpath(given, strict=True)
        except RuntimeError as exc:
            raise OutputPathError(given, what, "is a loop of symbolic links") from exc
        except OSError:
            pass  # a dangling link: its target is created
    if not folder and is_stream(given):
        if not os.access(given, os.W_OK):
            raise OutputPathError(given, what, "exists and is not writable")
        return given
    p = resolve_target(given)
    target_dir = p if folder else p.parent
    if not folder and p.is_dir():
        raise OutputPathError(given, what, "is a folder; give a file name inside it")
    if folder and p.exists() and not p.is_dir():
        raise OutputPathError(given, what, "is a file; give a folder")
    for parent in [target_dir, *target_dir.parents]:
        if parent.exists():
            if not parent.is_dir():
                raise OutputPathError(given, what, f"lies under {parent}, which is a file")
            break
    try:
        target_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(
            given, what, f"its folder cannot be created ({exc.strerror})"
        ) from exc
    try:  # the only reliable test (permissions, read-only mounts, /proc): write a file there
        fd, probe = tempfile.mkstemp(prefix=".coop_qp-probe.", dir=target_dir)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputPathError(
            given, what, f"the folder {target_dir} is not writable ({exc.strerror})"
        ) from exc
    if not folder and p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(given, what, "exists and is not writable")
    return given


def _identity(path: str | Path) -> tuple[str, object]:
    """What a path is on disk: its (device, inode) if it exists, else its real path."""
    p = Path(path).expanduser()
    try:
        st = os.stat(p)
        return ("inode", (st.st_dev, st.st_ino))
    except OSError:
        return ("path", os.path.realpath(os.path.abspath(p)))


def check_distinct(
    outputs: Mapping[str, str | Path | None], inputs: Mapping[str, str | Path | None] = {}
) -> None:
    """Refuse an output that is one of the command's inputs or another of its outputs.

    Paths are compared by what they are on disk (the same file through a link, a relative
    and an absolute name, a hard link), so ``--json x.npz --save x.npz``, ``--out TASK.toml``
    or ``replay run.npz --html run.npz`` are refused before anything runs. Devices and FIFOs
    (``/dev/null``, ``/dev/stdout``) may receive several outputs.

    Args:
        outputs: option name -> output path (None or "" entries are skipped).
        inputs: option name -> input path (the task file, the log read, the store).

    Raises:
        OutputPathError: two of them are the same file; the message names both options.
    """
    seen: dict[tuple[str, object], str] = {}
    for label, path in inputs.items():
        if path:
            seen.setdefault(_identity(path), label)
    for label, path in outputs.items():
        if not path or str(path) == "-":
            continue
        if is_stream(path):
            continue
        ident = _identity(path)
        if ident in seen:
            other = seen[ident]
            kind = "an input" if other in inputs else "another output"
            raise OutputPathError(
                path,
                label,
                f"is the same file as {other} ({kind} of this command); writing it would "
                f"destroy it. Give {label} another path",
            )
        seen[ident] = label


def _open_stream(target: Path) -> BinaryIO:
    """``target`` (a device or FIFO) open for writing; a FIFO with no reader yet is waited
    for, and the wait is announced on stderr."""
    try:
        fd = os.open(target, os.O_WRONLY | getattr(os, "O_NONBLOCK", 0))  # none on Windows
    except OSError as exc:
        if exc.errno != errno.ENXIO:  # ENXIO: a FIFO that nobody reads yet
            raise
        print(f"coop-qp: waiting for a reader of the FIFO {target} ...", file=sys.stderr)
        fd = os.open(target, os.O_WRONLY)
    else:
        os.set_blocking(fd, True)
    return os.fdopen(fd, "wb")


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path to write; moved onto ``path`` when the block succeeds.

    A symbolic link at ``path`` is followed: its target is replaced. A device or FIFO at
    ``path`` receives the bytes written (the temporary file is elsewhere). The temporary file
    is removed if the block raises (Ctrl-C included), so a failed write never replaces a good
    file and leaves no debris.
    """
    given = Path(path).expanduser()
    stream = is_stream(given)  # follows links: /dev/stdout is a link to a pipe or a tty
    target = given if stream else resolve_target(given)
    folder = Path(tempfile.gettempdir()) if stream else target.parent
    try:
        if not stream:
            folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    except OSError as exc:
        raise OutputPathError(given, "output", f"cannot be written ({exc.strerror})") from exc
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp's 0600 would make outputs private
    try:
        yield tmp_path
        if stream:
            with open(tmp_path, "rb") as src, _open_stream(target) as dst:
                shutil.copyfileobj(src, dst)
            tmp_path.unlink()
        else:
            os.replace(tmp_path, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise OutputPathError(given, "output", f"cannot be written ({exc.strerror})") from exc
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (flushed to disk before the rename)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    return Path(path)


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))
