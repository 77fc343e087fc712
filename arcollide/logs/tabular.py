"""CSV and Parquet logs (docs/formats.md, CSV and Parquet).

One row per sample: ``t`` [s], then per joint ``J``: ``q_J`` [rad], ``dq_J``
[rad/s], ``tau_J`` [N m], and optionally ``dq_ref_J`` [rad/s], ``q_ref_J``
[rad]. The writers put the columns in that order, joint by joint; the readers
accept any order. Joint names come from the ``tau_`` columns (``tau_`` is the
one prefix no other column starts with), in the order those columns appear.

Both formats round-trip exactly: CSV numbers are written as the shortest
text that reads back to the same float64 (what ``repr`` prints) and parsed
with a correctly rounding parser; Parquet stores the float64 bits. Parquet
files also keep the joint order and the log's JSON-serializable metadata in
the schema metadata under ``arcollide``.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from arcollide._fileio import atomic_path
from arcollide._serialize import json_ready
from arcollide._storage import as_path, source_of
from arcollide.errors import LogError
from arcollide.logs.derivative import DEFAULT_CUTOFF_HZ, differentiate
from arcollide.logs.jointlog import JointLog
from arcollide.logs.timeorder import check_time_order

_SIGNALS = ("q", "dq", "tau", "dq_ref", "q_ref")
# Rows copied at a time when the joint columns are stacked into an (N, n)
# array: the block being filled stays in cache, so each value is written to
# memory once, not once per column.
_STACK_ROWS = 16384


def column_names(log: JointLog) -> list[str]:
    """Columns the writers produce for ``log``, in order."""
    cols = ["t"]
    for name in log.joint_names:
        cols += [f"q_{name}", f"dq_{name}", f"tau_{name}"]
        if log.dq_ref is not None:
            cols.append(f"dq_ref_{name}")
        if log.q_ref is not None:
            cols.append(f"q_ref_{name}")
    return cols


def _table(log: JointLog):
    import pyarrow as pa

    arrays = {"t": log.t}
    for j, name in enumerate(log.joint_names):
        arrays[f"q_{name}"] = log.q[:, j]
        arrays[f"dq_{name}"] = log.dq[:, j]
        arrays[f"tau_{name}"] = log.tau[:, j]
        if log.dq_ref is not None:
            arrays[f"dq_ref_{name}"] = log.dq_ref[:, j]
        if log.q_ref is not None:
            arrays[f"q_ref_{name}"] = log.q_ref[:, j]
    return pa.table({k: pa.array(np.ascontiguousarray(v), type=pa.float64()) for k, v in arrays.items()})


def write_csv(log: JointLog, path: str | Path) -> Path:
    """Write ``log`` as CSV (atomically). Returns the path."""
    import pyarrow.csv as pacsv

    path = Path(path)
    table = _table(log)
    header = io.StringIO()
    csv.writer(header, lineterminator="\n").writerow(table.column_names)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header.getvalue().encode("utf-8"))
            pacsv.write_csv(table, fh, pacsv.WriteOptions(include_header=False))
    return path


def write_parquet(log: JointLog, path: str | Path) -> Path:
    """Write ``log`` as Parquet (atomically). Returns the path."""
    import pyarrow.parquet as pq

    path = Path(path)
    table = _table(log)
    # free-form metadata: what is not plain data is left out
    meta = {"joint_names": list(log.joint_names), "metadata": json_ready(log.metadata, drop_unknown=True)}
    table = table.replace_schema_metadata({"arcollide": json.dumps(meta, sort_keys=True)})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def _split_columns(path: Path, columns: list[str]) -> tuple[list[str], dict[str, bool], list[str]]:
    if "t" not in columns:
        raise LogError(f"{path}: no 't' column (columns: {', '.join(columns[:8])}"
                       f"{', ...' if len(columns) > 8 else ''})")
    if len(set(columns)) != len(columns):
        dup = sorted({c for c in columns if columns.count(c) > 1})
        raise LogError(f"{path}: repeated columns {dup}")
    names = [c[len("tau_"):] for c in columns if c.startswith("tau_")]
    if not names:
        raise LogError(f"{path}: no tau_<joint> columns, so no joints (expected t, q_J, dq_J, tau_J)")
    missing_q = [f"q_{n}" for n in names if f"q_{n}" not in columns]
    if missing_q:
        raise LogError(f"{path}: missing columns {missing_q}")
    has = {}
    for sig in ("dq", "dq_ref", "q_ref"):
        present = [f"{sig}_{n}" in columns for n in names]
        if any(present) and not all(present):
            absent = [f"{sig}_{n}" for n, p in zip(names, present) if not p]
            raise LogError(f"{path}: {sig} columns for some joints only; missing {absent}")
        has[sig] = all(present)
    used = {"t"} | {f"{s}_{n}" for s in _SIGNALS for n in names}
    extra = [c for c in columns if c not in used]
    return names, has, extra


def _joint_order(path: Path, columns: list[str], meta_in: dict | None) -> tuple[list[str], dict[str, bool], list[str]]:
    """Joint names (in the file's stored order when it has one), which signals are present, extra columns."""
    names, has, extra = _split_columns(path, columns)
    if "joint_names" in (meta_in or {}) and sorted(meta_in["joint_names"]) == sorted(names):
        names = list(meta_in["joint_names"])
    return names, has, extra


def _build(path: Path, fmt: str, columns: dict[str, np.ndarray], meta_in: dict | None,
           velocity_cutoff_hz: float, stacked: dict[str, np.ndarray] | None = None) -> JointLog:
    """The log of a table's ``columns``; ``stacked`` may give signals already as (N, n) arrays in joint order."""
    names, has, extra = _joint_order(path, list(columns), meta_in)
    t = columns["t"]
    if t.size == 0:
        raise LogError(f"{path}: log is empty (no samples)")

    def stack(sig: str) -> np.ndarray:
        if stacked is not None and sig in stacked:
            return stacked[sig]
        return _stack([columns[f"{sig}_{n}"] for n in names])

    bad_t = ~np.isfinite(t)
    if bad_t.any():
        i = int(np.argmax(bad_t))
        raise LogError(f"{path}: t is {t[i]} in row {i + 1} (empty, NaN or Inf)")
    recorded = [columns[c] for c in columns if c != "t"]
    # CSV: the file's line numbers (line 1 is the header); Parquet: rows counted from 1
    sample = (lambda i: f"line {i + 2}") if fmt == "csv" else (lambda i: f"row {i + 1}")
    keep = check_time_order(t, recorded, str(path), sample)
    meta = dict((meta_in or {}).get("metadata", {}))
    meta.update({"format": fmt, "file_joint_names": list(names)})
    if extra:
        meta["extra_columns"] = extra
    q = stack("q")
    dropped = int((~keep).sum())
    if has["dq"]:
        dq = stack("dq")
        meta["velocity_source"] = meta.get("velocity_source", "recorded")
    else:
        dq = None
    arrays = {"q": q, "dq": dq, "tau": stack("tau"),
              "dq_ref": stack("dq_ref") if has["dq_ref"] else None,
              "q_ref": stack("q_ref") if has["q_ref"] else None}
    if dropped:
        t = t[keep]
        arrays = {k: (None if v is None else v[keep]) for k, v in arrays.items()}
    if arrays["dq"] is None:
        arrays["dq"], how = differentiate(t, arrays["q"], cutoff_hz=velocity_cutoff_hz)
        meta["velocity_source"] = "differentiated"
        meta["velocity_filter"] = how
    meta["duplicate_stamps_dropped"] = dropped
    meta["target_has_velocity"] = arrays["dq_ref"] is not None
    meta["target_has_position"] = arrays["q_ref"] is not None
    return JointLog(t=t, joint_names=tuple(names), source=path, metadata=meta, **arrays)


def _stack(cols: list[np.ndarray]) -> np.ndarray:
    """``np.column_stack(cols)`` of equal-length float64 columns, block of rows by block."""
    out = np.empty((cols[0].size, len(cols)))
    for s in range(0, out.shape[0], _STACK_ROWS):
        block = out[s : s + _STACK_ROWS]
        for j, col in enumerate(cols):
            block[:, j] = col[s : s + _STACK_ROWS]
    return out


def _values(array) -> np.ndarray:
    """The numbers of one pyarrow Array (a column of one batch or chunk) as a numpy array.

    A column without nulls is a read-only view of Arrow's own buffer;
    pyarrow's ``to_numpy`` would import pandas for it (0.3-0.5 s, more than
    reading a ten-minute log). Columns with nulls (NaN then) and other
    types go through ``to_numpy``.
    """
    import pyarrow as pa

    numbers = pa.types.is_integer(array.type) or pa.types.is_floating(array.type)  # fixed width, one buffer
    if not numbers or array.null_count:
        return np.asarray(array.to_numpy(zero_copy_only=False))
    dtype = array.type.to_pandas_dtype()  # a numpy type; pandas is not imported for it
    itemsize = np.dtype(dtype).itemsize
    view = np.frombuffer(array.buffers()[1], dtype=dtype, count=len(array), offset=array.offset * itemsize)
    view.flags.writeable = False  # Arrow's memory: the table may share it
    return view


def _column(chunked) -> np.ndarray:
    """A pyarrow ChunkedArray (a table's column) as one float64 array."""
    parts = [_values(chunk) for chunk in chunked.chunks]
    if not parts:
        return np.empty(0)
    return np.asarray(parts[0] if len(parts) == 1 else np.concatenate(parts), dtype=np.float64)


def read_csv(path: str | Path, velocity_cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> JointLog:
    """Read a CSV log.

    Parameters
    ----------
    path : str or Path
        CSV file with a header row (see the module docstring for columns).
    velocity_cutoff_hz : float
        Used only when there are no ``dq_`` columns and velocity is
        differentiated from position.

    Raises
    ------
    LogError
        Missing file, missing columns, non-numeric cells, empty log, NaN/Inf,
        time going backwards.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    path = as_path(path)
    if not path.is_file():
        raise LogError(f"No such file: {path}")
    try:
        with path.open("r", newline="", encoding="utf-8-sig") as fh:
            header = next(csv.reader(fh), None)
    except UnicodeDecodeError:
        raise LogError(f"{path}: not a text CSV file") from None
    if not header:
        raise LogError(f"{path}: empty file (no header row)")
    header = [h.strip() for h in header]
    _split_columns(path, header)
    try:
        with source_of(path) as src:
            table = pacsv.read_csv(
                src,
                read_options=pacsv.ReadOptions(column_names=header, skip_rows=1),
                convert_options=pacsv.ConvertOptions(column_types={h: pa.float64() for h in header}),
            )
    except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        msg = str(exc).splitlines()[0]
        raise LogError(f"{path}: not a numeric CSV log ({msg})") from None
    columns = {name: _column(table.column(name)) for name in header}
    return _build(path, "csv", columns, None, velocity_cutoff_hz)


def read_parquet(path: str | Path, velocity_cutoff_hz: float = DEFAULT_CUTOFF_HZ) -> JointLog:
    """Read a Parquet log (same columns as CSV).

    Raises
    ------
    LogError
        Missing file, not Parquet, missing columns, non-float columns, empty
        log, NaN/Inf, time going backwards.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = as_path(path)
    if not path.is_file():
        raise LogError(f"No such file: {path}")
    # a local file mapped, not read: pyarrow then decodes from the page cache without first
    # copying the file into its own buffers; a URL through an fsspec file, read as it goes
    with source_of(path) as src:
        try:
            pf = pq.ParquetFile(src, memory_map=isinstance(src, Path))
        except (pa.ArrowInvalid, OSError) as exc:
            msg = str(exc).splitlines()[0]
            raise LogError(f"{path}: not a readable Parquet file ({msg})") from None
        return _parquet_log(pf, path, velocity_cutoff_hz)


def _parquet_log(pf, path, velocity_cutoff_hz: float) -> JointLog:
    """The log of an open ``pyarrow.parquet.ParquetFile`` (see :func:`read_parquet`)."""
    import pyarrow as pa

    schema = pf.schema_arrow
    meta_in = None
    raw_meta = (schema.metadata or {}).get(b"arcollide")
    if raw_meta:
        try:
            meta_in = json.loads(raw_meta)
        except ValueError:
            meta_in = None
    numeric = []
    for fld in schema:
        if not (pa.types.is_floating(fld.type) or pa.types.is_integer(fld.type)):
            if fld.name == "t" or fld.name.split("_", 1)[0] in ("q", "dq", "tau"):
                raise LogError(f"{path}: column {fld.name} has type {fld.type}, expected float64")
            continue
        numeric.append(fld.name)
    names, has, _extra = _joint_order(path, numeric, meta_in)
    # A block of rows at a time, each column straight into its place in the
    # (N, n) signal arrays: the data is copied once, the block being filled
    # stays in cache, and pyarrow's memory for one block is reused for the
    # next (a whole table, then its columns, then the stacked arrays took
    # three times the memory and most of the reading time).
    n_rows = pf.metadata.num_rows
    stacked = {sig: np.empty((n_rows, len(names))) for sig in _SIGNALS
               if sig in ("q", "tau") or has.get(sig)}
    places: dict[str, list[np.ndarray]] = {name: [] for name in numeric}
    for sig, arr in stacked.items():
        for j, joint in enumerate(names):
            places[f"{sig}_{joint}"].append(arr[:, j])
    columns = {name: where[0] if where else np.empty(n_rows) for name, where in places.items()}
    dests = [places[name] or [columns[name]] for name in numeric]
    try:
        row = 0
        for batch in pf.iter_batches(batch_size=_STACK_ROWS, columns=numeric):
            end = row + batch.num_rows
            for k, where in enumerate(dests):
                values = _values(batch.column(k))
                for dest in where:
                    dest[row:end] = values
            row = end
    except (pa.ArrowInvalid, OSError, ValueError) as exc:
        msg = str(exc).splitlines()[0]
        raise LogError(f"{path}: not a readable Parquet file ({msg})") from None
    if row != n_rows:
        raise LogError(f"{path}: not a readable Parquet file (row groups hold {row} rows, "
                       f"the footer says {n_rows})")
    return _build(path, "parquet", columns, meta_in, velocity_cutoff_hz, stacked=stacked)
