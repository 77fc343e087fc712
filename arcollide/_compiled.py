"""The optional compiled kernels, found once per process.

Two C extensions are built with the package where a C compiler is found
(setup.py); each speeds up one stage and has a numpy formulation beside it
that gives the same results to rounding:

* ``_arcollide_rigid`` (``arcollide/robot/_rigid.c``): the observer's model
  terms, :func:`arcollide.robot.dynamics.observer_terms`;
* ``_arcollide_recurrences`` (``arcollide/detect/_recurrences.c``): the
  first-order linear recurrence of every filter in
  :mod:`arcollide.detect.filters`, the presliding state
  (:func:`arcollide.detect.filters.presliding_state`) and the play operator
  of :func:`arcollide.friction.standstill.play`.

An extension left from another version of arcollide, which may read its
arguments differently, is not used: each carries a ``KERNEL_VERSION`` that
must be the one its caller was written for. They are top-level modules, not
in the package, so a test run from a source tree (whose ``arcollide/`` holds
no build) finds the ones installed with it.
"""

from __future__ import annotations

import importlib
from functools import lru_cache

RIGID_VERSION = 1
"""``KERNEL_VERSION`` of ``_arcollide_rigid`` that :mod:`arcollide.robot.dynamics` calls."""

RECURRENCES_VERSION = 2
"""``KERNEL_VERSION`` of ``_arcollide_recurrences`` that the filters call."""


@lru_cache(maxsize=None)
def extension(name: str, version: int):
    """The compiled module ``name`` if it is built and of ``version``, else None."""
    try:
        module = importlib.import_module(name)
    except ImportError:
        return None
    return module if getattr(module, "KERNEL_VERSION", None) == version else None


def rigid():
    """``_arcollide_rigid`` or None (:mod:`arcollide.robot.dynamics` then runs its numpy kernel)."""
    return extension("_arcollide_rigid", RIGID_VERSION)


def recurrences():
    """``_arcollide_recurrences`` or None (the filters then run their numpy scans)."""
    return extension("_arcollide_recurrences", RECURRENCES_VERSION)


def available() -> dict[str, bool]:
    """Which compiled kernels this process uses, by module name."""
    return {"_arcollide_rigid": rigid() is not None, "_arcollide_recurrences": recurrences() is not None}
