#!/usr/bin/env python3
"""Bootstrap for a fresh clone: needs only Python >= 3.11 on the PATH.

    python3 dev.py test [PYTEST ARGS]     run the test suite
    python3 dev.py COMMAND [ARGS]         run `lammps-heap COMMAND ARGS`

The first call makes ``.venv/`` beside this file and installs the package with its test
tools into it (``pip install -e .[test]``); later calls reuse it, and reinstall only when
pyproject.toml changes.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP = VENV / ".lammps-heap-installed"


def _python() -> Path:
    return VENV / "bin" / "python"


def _wanted_stamp() -> str:
    return hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()


def ensure_venv() -> Path:
    if sys.version_info < (3, 11):  # noqa: UP036 (dev.py runs under any python3 on the PATH)
        sys.exit(f"dev.py: Python >= 3.11 is needed, this is {sys.version.split()[0]}")
    if not _python().exists():
        print(f"dev.py: creating {VENV}", file=sys.stderr)
        venv.EnvBuilder(with_pip=True).create(VENV)
    if not STAMP.exists() or STAMP.read_text() != _wanted_stamp():
        print(
            "dev.py: installing lammps-heap and its dependencies (first run only)", file=sys.stderr
        )
        pip = [str(_python()), "-m", "pip", "install", "--disable-pip-version-check", "-q"]
        subprocess.run([*pip, "-e", f"{ROOT}[test]"], check=True)
        STAMP.write_text(_wanted_stamp())
    return _python()


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    python = str(ensure_venv())
    if argv[0] == "test":
        return subprocess.call([python, "-m", "pytest", *argv[1:]], cwd=ROOT)
    return subprocess.call([python, "-m", "lammps_heap", *argv])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
