"""Columnar results as Parquet: a flight's time series and a sweep's records, readable by
pandas, polars or any Arrow reader without tiltcopter installed.

Every column carries its unit in the field's metadata (``b"unit"``), and the file's schema
metadata holds them all as JSON under ``b"tiltcopter.units"`` (with ``b"tiltcopter.version"``).
Files are written atomically (``files.atomic_path``).

A missing value (a sample after a vehicle stopped, logged as NaN) is a null in Parquet and an
empty field in the CSV (``write_csv``), the convention of pandas, polars and Arrow readers:
both read back as the same missing cells (NaN in pandas, null in polars).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .files import atomic_path

__all__ = ["write_timeseries", "write_records", "write_csv"]


def _write(path, columns: dict, units: dict) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from . import __version__

    fields, arrays = [], []
    for name, values in columns.items():
        arr = pa.array(values, from_pandas=True)            # NaN -> null: missing, as in the CSV
        fields.append(pa.field(name, arr.type, metadata={"unit": units.get(name, "")}))
        arrays.append(arr)
    meta = {"tiltcopter.units": json.dumps(units), "tiltcopter.version": __version__}
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return Path(path)


def write_timeseries(path, result) -> Path:
    """``result.to_table()`` (one row per vehicle and sample) as Parquet, units from ``result.columns()``."""
    table = result.to_table()
    units = dict(result.columns())
    return _write(path, {name: np.asarray(table[name]) for name in units}, units)


def _flat(rec: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in rec.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        elif isinstance(v, (list, tuple)):
            out[f"{prefix}{k}"] = json.dumps(v)         # a nested list stays one text cell
        else:
            out[f"{prefix}{k}"] = v
    return out


def write_records(path, records) -> Path:
    """Sweep records (dicts of numbers, text, booleans and ``None``; nested dicts become dotted
    columns) as Parquet, one row per record, units from ``metrics.unit_of`` where it knows them."""
    from .metrics import unit_of

    rows = [_flat(r) for r in records]
    names = list(dict.fromkeys(k for r in rows for k in r))
    units = {}
    for k in names:
        try:
            units[k] = unit_of(k)
        except KeyError:
            units[k] = ""
    columns = {k: [r.get(k) for r in rows] for k in names}
    return _write(path, columns, units)


def write_csv(path, result, fmt: str = "%.9g") -> Path:
    """``result.to_table()`` as CSV: a header of ``name [unit]``, one row per vehicle and sample,
    numbers in ``fmt``; a missing value (NaN) is an empty field."""
    table = result.to_table()
    units = dict(result.columns())
    data = np.column_stack([np.asarray(table[k], dtype=float) for k in units])
    cells = np.char.mod(fmt, data)
    cells[np.isnan(data)] = ""
    lines = [",".join(f"{k} [{u}]" for k, u in units.items())] + [",".join(row) for row in cells.tolist()]
    with atomic_path(path) as tmp:
        Path(tmp).write_text("\n".join(lines) + "\n")
    return Path(path)
