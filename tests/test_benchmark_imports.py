"""Every name the benchmark scripts import from arcollide exists.

The benchmarks are scripts, not collected by pytest, and most import inside
their functions: a refactor that moves or removes a name (``json_default``
went into ``arcollide._serialize.to_json``) broke ``bench_cluster.py`` half
way through an hour's run without any test noticing.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

BENCHMARKS = sorted((Path(__file__).parent / "benchmarks").glob("bench_*.py"))


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "arcollide":
            for alias in node.names:
                yield node.module, alias.name
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "arcollide":
                    yield alias.name, None


@pytest.mark.parametrize("path", BENCHMARKS, ids=[p.name for p in BENCHMARKS])
def test_benchmark_imports_resolve(path):
    missing = []
    for module, name in _imports(path):
        mod = importlib.import_module(module)
        if name is not None and not hasattr(mod, name):
            try:
                importlib.import_module(f"{module}.{name}")
            except ImportError:
                missing.append(f"{module}.{name}")
    assert not missing, f"{path.name} imports names arcollide no longer has: {missing}"


def test_there_are_benchmarks():
    assert len(BENCHMARKS) >= 10
