"""Installation facts: LAMMPS loads without LD_LIBRARY_PATH, the console script exists."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def _clean_env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("LD_LIBRARY_PATH", None)
    return env


def test_import_makes_lammps_loadable_without_ld_library_path():
    code = (
        "import lammps_heap, lammps\n"
        "l = lammps.lammps(cmdargs=['-log', 'none', '-screen', 'none'])\n"
        "print(l.version(), l.has_package('GRANULAR'))\n"
        "l.close()\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=_clean_env(), check=True
    ).stdout.split()
    assert int(out[0]) >= 20250722 and out[1] == "True"


def test_console_script_equals_module():
    script = Path(sys.executable).parent / "lammps-heap"
    assert script.exists()
    a = subprocess.run([str(script), "--help"], capture_output=True, text=True, check=True)
    b = subprocess.run(
        [sys.executable, "-m", "lammps_heap", "--help"], capture_output=True, text=True, check=True
    )
    assert a.stdout.replace("lammps-heap", "X") == b.stdout.replace("lammps-heap", "X")


def test_importing_the_package_prints_nothing():
    result = subprocess.run(
        [sys.executable, "-c", "import lammps_heap.analysis, lammps_heap.engine"],
        capture_output=True,
        text=True,
        env=_clean_env(),
        check=True,
    )
    assert result.stdout == "" and result.stderr == ""
