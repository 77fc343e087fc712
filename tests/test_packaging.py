"""What an installed arcollide carries: every package, the sample data and the configs.

The subprocess tests run from an empty directory, so they see the installed
package (site-packages in CI, the editable finder in a development install),
never the repository's ``data/`` and ``configs/`` by accident of the cwd.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]


def _console_script() -> str:
    return shutil.which("arcollide") or str(Path(sys.executable).parent / "arcollide")


def _run_elsewhere(tmp_path, args, **kw):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["MPLBACKEND"] = "Agg"
    return subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300, **kw)


def test_every_source_package_is_listed_for_the_wheel():
    on_disk = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "arcollide").rglob("__init__.py")}
    mapped = set(SETUPTOOLS["package-dir"])
    assert set(SETUPTOOLS["packages"]) == on_disk | mapped
    assert {SETUPTOOLS["package-dir"][k] for k in mapped} == {"data", "configs"}


def test_package_data_globs_cover_every_bundled_file():
    data = SETUPTOOLS["package-data"]
    for package, directory in SETUPTOOLS["package-dir"].items():
        for path in (ROOT / directory).iterdir():
            if path.is_file() and not path.name.startswith("."):
                assert any(fnmatch.fnmatch(path.name, g) for g in data[package]), f"{directory}/{path.name}"


def test_installed_package_finds_its_sample_data_and_configs_from_any_directory(tmp_path):
    probe = (
        "import hashlib, json\n"
        "from arcollide.bundled import sample_data_dir, config_path\n"
        "from arcollide.demo import split_data\n"
        "d = sample_data_dir()\n"
        "manifest = dict(reversed(l.split()) for l in (d / 'MANIFEST').read_text().splitlines() if l.strip())\n"
        "bad = [n for n, h in manifest.items() if hashlib.sha256((d / n).read_bytes()).hexdigest() != h]\n"
        "split = split_data(d)\n"
        "print(json.dumps({'n': len(manifest), 'bad': bad, 'sweeps': len(split.sweeps),\n"
        "                  'holdout': len(split.holdout), 'robot': str(config_path()),\n"
        "                  'detector': config_path('ar10-detector.toml').is_file()}))\n"
    )
    res = _run_elsewhere(tmp_path, [sys.executable, "-c", probe])
    assert res.returncode == 0, res.stderr
    found = json.loads(res.stdout)
    manifest = (ROOT / "data" / "MANIFEST").read_text().split()
    assert found["n"] == len(manifest) // 2 and found["bad"] == []
    assert found["sweeps"] == 6 and found["holdout"] == 2
    assert found["robot"].endswith("ar10.toml") and found["detector"]


def test_default_robot_works_outside_a_clone(tmp_path):
    exe = _console_script()
    res = _run_elsewhere(tmp_path, [exe, "simulate", "collisions", "--free", "--n-logs", "1", "--duration", "5",
                                    "--out", "out", "--json"])
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "out" / "free_01.mcap").is_file()
    res = _run_elsewhere(tmp_path, [exe, "demo", "--help"])
    shown = " ".join(res.stdout.split())
    assert res.returncode == 0 and "(bundled data/)" in shown and "(bundled configs/ar10.toml)" in shown
    # a bundled config that is not there is one line naming what is
    probe = "from arcollide.bundled import config_path\nconfig_path('ar11.toml')\n"
    res = _run_elsewhere(tmp_path, [sys.executable, "-c", probe])
    assert res.returncode != 0 and "bundled: ar10-detector.toml, ar10.toml, ur5e.urdf" in res.stderr


def test_bundled_sample_data_is_the_repository_data(tmp_path):
    # asked of the installed package from another directory (in this process arcollide is the source tree,
    # whose data/ would be compared with itself)
    probe = "from arcollide.bundled import sample_data_dir\nprint(sample_data_dir())\n"
    res = _run_elsewhere(tmp_path, [sys.executable, "-c", probe])
    assert res.returncode == 0, res.stderr
    installed = Path(res.stdout.strip())
    manifest = (installed / "MANIFEST").read_bytes()
    assert hashlib.sha256(manifest).hexdigest() == hashlib.sha256((ROOT / "data" / "MANIFEST").read_bytes()).hexdigest()
    for name in (ROOT / "data").iterdir():
        assert (installed / name.name).read_bytes() == name.read_bytes(), name.name
