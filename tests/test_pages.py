"""The commands that read each log once ask numpy for ordinary memory pages (arcollide/_pages.py says why)."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from arcollide._pages import HUGEPAGE_ENV, command_of, prefer_small_pages


def test_prefer_small_pages_sets_the_default_for_detect(monkeypatch):
    monkeypatch.setenv(HUGEPAGE_ENV, "")  # recorded, so the test leaves the variable as it found it
    monkeypatch.delenv(HUGEPAGE_ENV)
    prefer_small_pages("detect")
    assert os.environ[HUGEPAGE_ENV] == "0"


@pytest.mark.parametrize("command", ["tune", "sensitivity", None])
def test_other_commands_keep_numpys_default(monkeypatch, command):
    monkeypatch.setenv(HUGEPAGE_ENV, "")  # recorded, so the test leaves the variable as it found it
    monkeypatch.delenv(HUGEPAGE_ENV)
    prefer_small_pages(command)
    assert HUGEPAGE_ENV not in os.environ


def test_prefer_small_pages_keeps_the_users_choice(monkeypatch):
    monkeypatch.setenv(HUGEPAGE_ENV, "1")
    prefer_small_pages("detect")
    assert os.environ[HUGEPAGE_ENV] == "1"


def test_command_of_skips_options():
    assert command_of(["--version"]) is None
    assert command_of(["-h", "info", "x.mcap"]) == "info"


@pytest.mark.parametrize("command, expected", [("info", "0"), ("tune", "None")])
def test_the_entry_point_sets_it_before_numpy_is_imported(command, expected):
    # a fresh interpreter without the variable: main() sets it (for info) before numpy is loaded
    probe = (
        "import os, sys\n"
        f"os.environ.pop({HUGEPAGE_ENV!r}, None)\n"
        "from arcollide.cli import main\n"
        "assert 'numpy' not in sys.modules\n"
        "try:\n"
        f"    main([{command!r}, '--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        f"print(os.environ.get({HUGEPAGE_ENV!r}))\n"
    )
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split()[-1] == expected


_FAULT_PROBE = """
import resource, sys
import numpy as np
from arcollide._pages import keep_freed_memory
command, megabytes, warm = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
took = keep_freed_memory(command)
small = [np.ones(1000) for _ in range(warm)]  # ordinary small allocations, which grow the heap
kept = []
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(6):
    block = np.ones(megabytes << 17)  # made and dropped as a command's per-sample arrays are
    kept.append(np.ones(16))  # and something small kept between them
    del block
print(took, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(command, megabytes, warm, **env):
    # ordinary pages in both (as these commands have them), so the faults count pages
    env = dict(os.environ, **{HUGEPAGE_ENV: "0"}, **env)
    res = subprocess.run([sys.executable, "-c", _FAULT_PROBE, command, str(megabytes), str(warm)],
                         capture_output=True, text=True, timeout=60, env=env)
    assert res.returncode == 0, res.stderr
    took, count = res.stdout.split()
    return took == "True", int(count)


def _huge_pages_always() -> bool:
    """The kernel gives anonymous memory huge pages unasked: faults then count 2 MiB pages, not 4 KiB ones."""
    try:
        return "[always]" in Path("/sys/kernel/mm/transparent_hugepage/enabled").read_text()
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
@pytest.mark.skipif(_huge_pages_always(), reason="transparent huge pages 'always': page faults count other pages")
@pytest.mark.parametrize("megabytes, warm", [(64, 20000), (5, 0), (24, 0)])
def test_read_once_commands_reuse_freed_memory_without_faulting_it_in_again(megabytes, warm):
    took, kept = _faults("info", megabytes, warm)
    if not took:
        pytest.skip("this C library has no mallopt(M_TOP_PAD)")
    untouched, default = _faults("tune", megabytes, warm)
    assert not untouched
    pages = (megabytes << 20) // resource.getpagesize()
    assert kept < 2 * pages  # faulted in once, then reused
    assert kept <= default  # never more than the allocator's own way (64 MB: mapped and faulted afresh each time)
    if megabytes > 32:
        assert default >= 5 * pages


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_an_allocator_the_user_tunes_is_left_alone():
    took, _ = _faults("info", 5, 0, MALLOC_TOP_PAD_="0")
    assert not took
    took, _ = _faults("info", 5, 0, GLIBC_TUNABLES="glibc.malloc.mmap_threshold=65536")
    assert not took
