"""Files and directories that are either written whole or not at all.

A failure half-way (a full disk, an exception, a kill) must leave what was there before: a model directory
the runtime and parity still open, a checkpoint that still loads. Each file goes to a temporary name in the
same directory, is fsynced and renamed over the target (``os.replace``: atomic on POSIX); a directory is
built under a temporary sibling name and swapped in with two renames (the previous one is removed after),
so a reader sees the old directory or the new one, never a mix.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def replacing_file(path: str | Path, mode: str = "w") -> Iterator:
    """``with replacing_file(p) as f: f.write(...)``: ``p`` becomes the new content on success, is untouched on failure."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600: the file gets the mode an ordinary open would give
    try:
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> Path:
    with replacing_file(path) as f:
        f.write(text)
    return Path(path)


@contextmanager
def replacing_directory(target: str | Path, keep_existing_files: bool = False) -> Iterator[Path]:
    """Yields a staging directory; on success it replaces ``target`` whole, on failure it is removed and ``target``
    is as it was. ``keep_existing_files``: the staging directory starts with copies of the target's files, for an
    update that adds or replaces some of them (quantize). Copies, not hard links: a writer that truncates a file
    in place would otherwise change the original through the shared inode."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.new-", dir=target.parent))
    os.chmod(staging, 0o777 & ~_umask())  # mkdtemp makes it 0700: another user (the vehicle's service) must read it
    try:
        if keep_existing_files and target.is_dir():
            shutil.copytree(target, staging, dirs_exist_ok=True)
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    previous = None
    if target.exists():
        previous = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
        os.rmdir(previous)
        os.rename(target, previous)
    os.rename(staging, target)
    if previous is not None:
        shutil.rmtree(previous, ignore_errors=True)

