"""`dyad export`: a run, a sweep or a study in the field's formats (LeRobot v3.0, BIDS, Parquet per channel).

`export(source, fmt, out)` resolves SOURCE to its sessions (source.py) and hands them to the format's
writer (FORMATS). Every writer streams the recordings, a message at a time, and writes the same bytes for
the same input; each carries the protocol's name and hash (docs/export.md).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from studies.export.errors import ExportError
from studies.export.source import ExportSource, resolve_source
from studies.storage.private_files import make_tree_private


def _lerobot(source: ExportSource, out: Path) -> Any:
    from studies.export.lerobot import export_lerobot

    return export_lerobot(source, out)


def _bids(source: ExportSource, out: Path) -> Any:
    from studies.export.bids import export_bids

    return export_bids(source, out)


def _parquet(source: ExportSource, out: Path) -> Any:
    from studies.export.parquet_tables import export_parquet

    return export_parquet(source, out)


# format -> writer; the writers' heavy imports (pyarrow, PyAV) wait until one runs
FORMATS: dict[str, Callable[[ExportSource, Path], Any]] = {"lerobot": _lerobot, "bids": _bids, "parquet": _parquet}

__all__ = ["FORMATS", "ExportError", "check_out", "export", "resolve_source"]


def check_out(out: str | Path) -> Path:
    """The output folder: new, or empty (an export never mixes with older files)."""
    path = Path(out)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise ExportError(f"--out {out} exists and is not an empty folder; give a new or empty folder")
    return path


def export(source: str | Path, fmt: str, out: str | Path, study: str | None = None) -> Any:
    """Export SOURCE to `out` in `fmt`; returns what the writer reports (info.json, rows per table, ...).
    Raises ExportError, before anything is written, for an unknown format, a SOURCE that holds no finished
    session, or an `out` that is not a new or empty folder."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r}; formats: {', '.join(FORMATS)}")
    path = check_out(out)
    sessions = resolve_source(source, study)
    path.mkdir(parents=True, exist_ok=True)
    written = FORMATS[fmt](sessions, path)
    make_tree_private(path)  # people's data: folders 0700, files 0600
    return written
