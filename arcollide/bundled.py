"""What ships with arcollide: the sample logs and the robot and detector configs.

The repository keeps them at its top, in ``data/`` (the sample set, see
``data/README.md``) and ``configs/`` (``ar10.toml``, ``ur5e.urdf``,
``ar10-detector.toml``). An installed package carries copies of both as
package data, ``arcollide/sample_data/`` and ``arcollide/configs/``
(``pyproject.toml`` maps the two directories), so ``arcollide demo`` and every
command's default ``--robot`` work from any directory after
``pip install arcollide``. The functions here find whichever is present:
the installed copy first, else the repository's own directory (an editable
install, or the source tree on ``sys.path``).
"""

from __future__ import annotations

from pathlib import Path

from arcollide.errors import ArcollideError

_PACKAGE = Path(__file__).resolve().parent

DEFAULT_ROBOT = "ar10.toml"
"""File name of the default nominal robot model among the bundled configs (the paper's AR10)."""


def _bundled_dir(installed: str, in_repository: str, marker: str) -> Path:
    for candidate in (_PACKAGE / installed, _PACKAGE.parent / in_repository):
        if (candidate / marker).is_file():
            return candidate
    raise ArcollideError(
        f"the bundled {in_repository}/ directory is missing from this installation "
        f"(looked in {_PACKAGE / installed} and {_PACKAGE.parent / in_repository}); reinstall arcollide"
    )


def sample_data_dir() -> Path:
    """Directory of the bundled sample logs (sweeps, labeled and collision-free logs, truth files, MANIFEST)."""
    return _bundled_dir("sample_data", "data", "MANIFEST")


def config_path(name: str = DEFAULT_ROBOT) -> Path:
    """Path of a bundled config file (``ar10.toml``, ``ur5e.urdf``, ``ar10-detector.toml``).

    Raises
    ------
    ArcollideError
        No bundled config of that name (naming the ones there are).
    """
    directory = _bundled_dir("configs", "configs", DEFAULT_ROBOT)
    path = directory / name
    if not path.is_file():
        there = ", ".join(sorted(p.name for p in directory.iterdir() if p.is_file()))
        raise ArcollideError(f"no bundled config {name!r} (bundled: {there})")
    return path
