"""A Parquet file written a row group at a time: rows are buffered up to `ROW_GROUP_ROWS`, then written,
so an export's memory is bounded by one row group whatever the session's length.

Deterministic: the same rows give the same bytes (pyarrow stores no time of writing); the file's
key-value metadata carries the protocol's name and hash.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

ROW_GROUP_ROWS = 8192


class TableWriter:
    def __init__(self, path: Path, schema: Any, metadata: dict[str, str], row_group_rows: int = ROW_GROUP_ROWS):
        import pyarrow.parquet as pq

        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.rows = path, 0
        self._schema = schema.with_metadata(
            {**(schema.metadata or {}), **{k.encode(): v.encode() for k, v in metadata.items()}}
        )
        self._writer = pq.ParquetWriter(path, self._schema, compression="zstd")
        self._columns: dict[str, list] = {name: [] for name in self._schema.names}
        self._buffered = 0
        self._limit = row_group_rows

    def add(self, row: dict[str, Any]) -> None:
        """One row: a value for every column of the schema."""
        for name, column in self._columns.items():
            column.append(row[name])
        self._buffered += 1
        if self._buffered >= self._limit:
            self.flush()

    def flush(self) -> None:
        import pyarrow as pa

        if not self._buffered:
            return
        arrays = [pa.array(self._columns[f.name], type=f.type) for f in self._schema]
        self._writer.write_table(pa.Table.from_arrays(arrays, schema=self._schema))
        self.rows += self._buffered
        self._columns = {name: [] for name in self._schema.names}
        self._buffered = 0

    def close(self) -> None:
        self.flush()
        self._writer.close()
