"""Benchmark: start-up time of the console script, against a bare interpreter.

Run as a script (not collected by pytest):

    python tests/benchmarks/bench_startup.py [--repeats 15]

Times, as medians of repeated runs in fresh processes:

* ``arcollide --help`` (the console script of this environment) and the
  named baseline ``python -c pass`` (interpreter start-up alone), measured
  alternately in the same run; the bar is ``arcollide --help`` under 0.3 s;
* the import of each command module, ``import arcollide.cli.<name>`` in a
  fresh interpreter (what `--help` pays per command: click's group help
  lists each command's short help, so it imports every command module);
* for scale, the import of the heavy dependencies the light paths avoid.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from arcollide.cli import COMMANDS

HEAVY = ("numpy", "scipy.signal", "pandas", "cvxpy", "yourdfpy", "matplotlib.pyplot")


def wall(cmd: list[str]) -> float:
    """Wall time in s of one run of ``cmd`` (output discarded)."""
    t0 = time.perf_counter()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return time.perf_counter() - t0


def import_time(module: str) -> float:
    """Time in s to import ``module`` in a fresh interpreter (timed inside it)."""
    code = (f"import time; t0 = time.perf_counter(); import {module}; "
            "print(time.perf_counter() - t0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip())


def median_of(fn, repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args(argv)
    exe = shutil.which("arcollide", path=str(Path(sys.executable).parent)) or shutil.which("arcollide")
    if exe is None:
        print("no arcollide console script found (pip install -e . first)", file=sys.stderr)
        return 2
    help_cmd = [exe, "--help"]
    pass_cmd = [sys.executable, "-c", "pass"]
    wall(help_cmd), wall(pass_cmd)  # warm the file cache
    t_help, t_pass = [], []
    for _ in range(args.repeats):  # alternate, so load changes hit both alike
        t_help.append(wall(help_cmd))
        t_pass.append(wall(pass_cmd))
    med_help, med_pass = statistics.median(t_help), statistics.median(t_pass)
    print(f"console script: {exe}")
    print(f"python -c pass (baseline):  {med_pass:6.3f} s  (median of {args.repeats}; "
          f"min {min(t_pass):.3f}, max {max(t_pass):.3f})")
    print(f"arcollide --help:           {med_help:6.3f} s  (median of {args.repeats}; "
          f"min {min(t_help):.3f}, max {max(t_help):.3f}), {med_help / med_pass:.1f}x the baseline, "
          f"{med_help - med_pass:.3f} s over it")
    print(f"bar: arcollide --help under 0.3 s: {'met' if med_help < 0.3 else 'NOT met'}")
    repeats = max(3, args.repeats // 3)
    print(f"\nimport in a fresh interpreter (median of {repeats}):")
    for _name, module, _attr in COMMANDS:
        print(f"  arcollide.cli.{module:<14} {median_of(lambda: import_time(f'arcollide.cli.{module}'), repeats):6.3f} s")
    print("heavy dependencies, for scale (not imported by the lines above):")
    for module in HEAVY:
        print(f"  {module:<28} {median_of(lambda: import_time(module), repeats):6.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
