"""Plain data for JSON and TOML: the one policy of every file and printout arcollide writes.

* **JSON** (every ``--json`` printout and ``.json`` file) is strict JSON: numpy
  scalars and arrays become Python numbers and lists, paths strings, tuples
  lists, and NaN and +/-inf become ``null``. JSON has no such numbers, and a
  CI job reading arcollide's output must not meet ``NaN`` where its parser
  expects a number; ``null`` reads as "not known" (a delay of a log with no
  detection, a rate over no free motion).
* **TOML** (detector, friction, fitted-model and truth files) has no null:
  ``None`` and NaN entries are left out, so a missing key reads as "not
  known". +/-inf are kept, because in these files they mean something: a
  threshold of ``inf`` is a criterion that does not watch that joint, a
  closed factor of ``inf`` a hard gate.

Objects that are not plain data raise ``TypeError`` when written, unless the
caller asks for them to be left out (``drop_unknown``: free-form metadata).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any


class _Unknown:
    """Marks a value that is not plain data, to be left out."""


_UNKNOWN = _Unknown()


def _plain(value: Any, np, *, finite_only: bool, digits: int | None, drop_unknown: bool) -> Any:
    """Plain Python data; None for a number JSON/TOML cannot hold (per ``finite_only``); _UNKNOWN for objects.

    ``np`` is numpy, passed in: the CLI imports this module at start-up, before anything needs numpy.
    """
    if isinstance(value, dict) or (hasattr(value, "items") and not isinstance(value, (str, bytes))):
        out = {}
        for k, v in value.items():
            c = _plain(v, np, finite_only=finite_only, digits=digits, drop_unknown=drop_unknown)
            if c is not _UNKNOWN:
                out[str(k)] = c
        return out
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        items = (_plain(v, np, finite_only=finite_only, digits=digits, drop_unknown=drop_unknown) for v in value)
        return [c for c in items if c is not _UNKNOWN]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        if math.isnan(f) or (finite_only and math.isinf(f)):
            return None
        return float(f"{f:.{digits}g}") if digits is not None and math.isfinite(f) else f
    if isinstance(value, Path):
        return str(value)
    if value is None or isinstance(value, str):
        return value
    if drop_unknown:
        return _UNKNOWN
    raise TypeError(f"not plain data: {type(value).__name__}")


def json_ready(value: Any, drop_unknown: bool = False) -> Any:
    """A strict-JSON copy of nested data (module policy: NaN and +/-inf become None).

    Parameters
    ----------
    value : any
        Dicts, lists, tuples, numpy scalars and arrays, numbers, strings, paths, None.
    drop_unknown : bool
        Leave out values that are none of these instead of raising.

    Raises
    ------
    TypeError
        A value that is not plain data (unless ``drop_unknown``).
    """
    import numpy as np

    return _plain(value, np, finite_only=True, digits=None, drop_unknown=drop_unknown)


def to_json(value: Any, indent: int | None = 2) -> str:
    """``value`` as strict JSON text (:func:`json_ready`), without a trailing newline."""
    return json.dumps(json_ready(value), indent=indent, allow_nan=False)


def toml_ready(value: Any, digits: int | None = None) -> Any:
    """A TOML-writable copy of nested data (module policy: None and NaN entries left out, +/-inf kept).

    Parameters
    ----------
    value : any
        As for :func:`json_ready`.
    digits : int, optional
        Round floats to this many significant digits (readable truth files).

    Raises
    ------
    TypeError
        A value that is not plain data.
    """

    def drop_none(v):
        if isinstance(v, dict):
            return {k: drop_none(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [drop_none(x) for x in v if x is not None]
        return v

    import numpy as np

    return drop_none(_plain(value, np, finite_only=False, digits=digits, drop_unknown=False))
