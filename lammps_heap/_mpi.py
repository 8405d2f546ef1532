"""Make the PyPI ``lammps`` wheel loadable without LD_LIBRARY_PATH.

The wheel's ``liblammps`` needs ``libmpi.so.12`` from the ``mpich`` wheel, which lands in
``<prefix>/lib`` where the library's rpath does not look (see
shared/notes/lammps-granular.md, Install). Loading it once with RTLD_GLOBAL lets the
dynamic linker resolve it for ``liblammps``.
"""

from __future__ import annotations

import ctypes
import os
import site
import sys

_LIBMPI = "libmpi.so.12"


def candidate_dirs() -> list[str]:
    dirs = [os.path.join(sys.prefix, "lib"), os.path.join(sys.base_prefix, "lib")]
    user_base = getattr(site, "USER_BASE", None) or site.getuserbase()
    dirs.append(os.path.join(user_base, "lib"))
    return dirs


def preload_mpi() -> str | None:
    """Load libmpi.so.12 globally if it is found; return its path (None if not found)."""
    for directory in candidate_dirs():
        path = os.path.join(directory, _LIBMPI)
        if os.path.exists(path):
            try:
                ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
            except OSError:
                continue
            return path
    return None


def lib_dir() -> str | None:
    """Directory holding libmpi.so.12, for LD_LIBRARY_PATH of child processes."""
    for directory in candidate_dirs():
        if os.path.exists(os.path.join(directory, _LIBMPI)):
            return directory
    return None
