"""Files and folders of study data that only the studio's own user may read: files 0600, folders 0700.

The studio's data folder holds people's data (the database and its WAL, recordings, checkpoints, reports,
exports). `dyad serve` sets the process umask to 0o077 (`private_umask`), so whatever it creates is
private; the writers named here also set the modes explicitly where they create a file or folder, so that
the modes hold when the code runs in another process (a test, `dyad run`, a notebook) and for files a
looser umask made before.
"""

from __future__ import annotations

import os
from pathlib import Path

FILE_MODE = 0o600
DIR_MODE = 0o700
PRIVATE_UMASK = 0o077


def private_umask() -> int:
    """Make every file and folder this process creates private from here on; returns the old umask."""
    return os.umask(PRIVATE_UMASK)


def private_dir(path: str | os.PathLike) -> Path:
    """Make the folder (and any missing parents) and set it to 0700: for the studio's own folders only (the
    data folder and those in it), never a folder a user named for something else."""
    path = Path(path)
    path.mkdir(mode=DIR_MODE, parents=True, exist_ok=True)
    os.chmod(path, DIR_MODE)
    return path


def private_file(path: str | os.PathLike) -> Path:
    """Set an existing file to 0600 (no-op when it is missing)."""
    path = Path(path)
    if path.exists():
        os.chmod(path, FILE_MODE)
    return path


def write_private(path: str | os.PathLike, data: bytes) -> None:
    """Write `data` to a new or truncated file created 0600 (never readable by others, not even briefly)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, FILE_MODE)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, FILE_MODE)  # a file that existed keeps its mode through O_CREAT


def make_tree_private(root: str | os.PathLike) -> None:
    """Set a folder tree a library wrote (a report, an export) to 0700 folders and 0600 files."""
    root = Path(root)
    if not root.is_dir():
        return
    os.chmod(root, DIR_MODE)
    for folder, dirs, files in os.walk(root):
        for name in dirs:
            os.chmod(os.path.join(folder, name), DIR_MODE)
        for name in files:
            os.chmod(os.path.join(folder, name), FILE_MODE)
