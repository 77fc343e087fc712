"""Time order of recorded samples: which breaks are harmless repeats and which are damage.

A log's sample times must increase. Recordings break that in three ways, and
every reader (MCAP, CSV, Parquet) treats them alike through
:func:`check_time_order`:

* **A repeated sample**: the same stamp and the same data (a message
  published or recorded twice). Harmless: the repeat is dropped and counted
  (``metadata["duplicate_stamps_dropped"]``, which ``arcollide info`` prints).
* **Time going backwards** (a clock reset, two recordings interleaved, a
  simulated clock restarted): the log is damaged. Sorting it by stamp would
  interleave two stretches of motion into one that never happened, and
  dropping the stamps that then collide would throw away samples with other
  data; either way ``detect`` would run on the wrong motion. It is an error
  naming the file, the sample and both stamps. arcollide does not sort: a
  user who knows which part of such a log is right cuts it out.
* **The same stamp with other data**: two samples claim one instant, so the
  log cannot say which came when. Also an error.

Order is the recording order: the order of the rows of a table, and for an
MCAP bag the order of the messages in the file (rosbag2 writes them as they
arrive). The MCAP reader does not sort by log time either, since a file whose
log time equals its header stamps would otherwise hide a backward jump by
sorting it away.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from arcollide.errors import LogError


def _seconds(stamp) -> str:
    if isinstance(stamp, (np.integer, int)):
        return f"{int(stamp) / 1e9:.9f} s"
    return f"{float(stamp):.6f} s"


def check_time_order(
    stamps: np.ndarray,
    data: Sequence[np.ndarray],
    where: str,
    sample: Callable[[int], str],
) -> np.ndarray:
    """Mask of the samples to keep; raise where time goes backwards or one instant has two samples.

    Parameters
    ----------
    stamps : ndarray, shape (M,)
        Sample times in recording order: int64 nanoseconds (MCAP) or float
        seconds (tables).
    data : sequence of ndarray, each shape (M,) or (M, k)
        Everything recorded with each stamp; two samples with equal stamps are
        a harmless repeat only if they agree in all of it (NaN equal to NaN:
        an empty field).
    where : str
        Prefix of the error message: the file, and the topic where there is one.
    sample : callable
        Index (0-based, recording order) to the sample's name in messages,
        for example ``lambda i: f"message {i + 1}"``.

    Returns
    -------
    ndarray of bool, shape (M,)
        False on the repeats to drop (the first of each run of equal samples
        is kept).

    Raises
    ------
    LogError
        Time goes backwards, or equal stamps carry different data; one line
        naming ``where``, both samples and both stamps.
    """
    stamps = np.asarray(stamps)
    if stamps.size < 2:
        return np.ones(stamps.size, dtype=bool)
    steps = np.diff(stamps)
    back = np.flatnonzero(steps < 0)
    if back.size:
        i = int(back[0])
        jump = (stamps[i] - stamps[i + 1]) / (1e9 if np.issubdtype(stamps.dtype, np.integer) else 1.0)
        raise LogError(
            f"{where}: time goes backwards at {sample(i + 1)}, stamped {_seconds(stamps[i + 1])} after "
            f"{sample(i)} at {_seconds(stamps[i])} (back {jump:.6g} s; a clock reset or two recordings "
            f"interleaved; {int(back.size)} backward step{'s' if back.size > 1 else ''} in all)"
        )
    repeat = np.flatnonzero(steps == 0)
    keep = np.ones(stamps.size, dtype=bool)
    if repeat.size == 0:
        return keep
    same = np.ones(repeat.size, dtype=bool)
    for arr in data:
        a = np.asarray(arr)
        first, second = a[repeat], a[repeat + 1]
        eq = (first == second) | (np.isnan(first) & np.isnan(second)) if a.dtype.kind == "f" else first == second
        same &= eq.reshape(repeat.size, -1).all(axis=1)
    if not same.all():
        i = int(repeat[np.argmin(same)])
        raise LogError(
            f"{where}: {sample(i + 1)} has the stamp of {sample(i)} ({_seconds(stamps[i])}) but other data: "
            f"two samples claim one instant, so the log cannot say which came when"
        )
    keep[repeat + 1] = False
    return keep
