"""Writing output files so that nothing is lost: checked before a run, replaced atomically.

Every file coop_qp writes (metrics JSON, run logs, HTML replays, plots, sweep stores that are
rewritten) goes to a temporary file in the same folder and is renamed into place with
:func:`os.replace`, so a crash or Ctrl-C leaves either the old file or the new one, never half
of one. :func:`check_output_path` is called before a long run, so a bad path is reported
before the simulation, not after it.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from coop_qp.exceptions import OutputPathError


def check_output_path(path: str | Path, what: str = "output", folder: bool = False) -> Path:
    """Check that ``path`` can be written (creating its parent folders); return it.

    Args:
        path: the file (or, with ``folder``, the folder) to be written.
        what: what it is, for the message (e.g. ``"--json"``).
        folder: ``path`` is a folder that will receive files.

    Raises:
        OutputPathError: the path is a folder where a file is expected (or the reverse), lies
            under a file, or cannot be written; the message names the path and the fix.
    """
    p = Path(path).expanduser()
    target_dir = p if folder else p.parent
    if not folder and p.is_dir():
        raise OutputPathError(p, what, "is a folder; give a file name inside it")
    if folder and p.exists() and not p.is_dir():
        raise OutputPathError(p, what, "is a file; give a folder")
    for parent in [target_dir, *target_dir.parents]:
        if parent.exists():
            if not parent.is_dir():
                raise OutputPathError(p, what, f"lies under {parent}, which is a file")
            break
    try:
        target_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(p, what, f"its folder cannot be created ({exc.strerror})") from exc
    try:  # the only reliable test (permissions, read-only mounts, /proc): write a file there
        fd, probe = tempfile.mkstemp(prefix=".coop_qp-probe.", dir=target_dir)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputPathError(
            p, what, f"the folder {target_dir} is not writable ({exc.strerror})"
        ) from exc
    if not folder and p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(p, what, "exists and is not writable")
    return p


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path``; renamed onto ``path`` when the block succeeds.

    The temporary file is removed if the block raises (Ctrl-C included), so a failed write
    never replaces a good file and leaves no debris.
    """
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    except OSError as exc:
        raise OutputPathError(p, "output", f"cannot be written ({exc.strerror})") from exc
    os.close(fd)
    tmp_path = Path(tmp)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)  # mkstemp's 0600 would make outputs private
    try:
        yield tmp_path
        os.replace(tmp_path, p)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise OutputPathError(p, "output", f"cannot be written ({exc.strerror})") from exc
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
