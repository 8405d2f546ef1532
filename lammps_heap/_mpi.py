"""MPI from the wheels: ``libmpi`` loaded into this process, and ``mpiexec`` for the ranks
of ``run --ranks N``.

The ``lammps`` wheel's ``liblammps`` needs ``libmpi.so.12`` from the ``mpich`` wheel,
which lands in ``<prefix>/lib`` where the library's rpath does not look (see
shared/notes/lammps-granular.md, Install). Loading it once with RTLD_GLOBAL lets the
dynamic linker resolve it for ``liblammps`` (:func:`preload_mpi`, at package import: this
module imports nothing else until a run needs ranks). Child ranks get that directory on
LD_LIBRARY_PATH instead (:func:`mpiexec_command`).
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


# ------------------------------------------------------------------ launching ranks
# A lone run gets 2 MPI ranks when the machine has 2 cores for it and the pile has at least
# this many grains. 2 ranks against one, steps/s of a flowing pile (benchmarks/RESULTS.md,
# "A lone point's two cores"): 0.82x at 320 grains, 1.30x at 587, 1.35x at 935, 1.49-1.55x
# at 2670 (the paper's pile).
AUTO_RANKS_MIN_GRAINS = 500


def free_cores() -> int:
    """The cores this process may run on."""
    affinity = getattr(os, "sched_getaffinity", None)
    return len(affinity(0)) if affinity is not None else (os.cpu_count() or 1)


def _mpiexec() -> str | None:
    import shutil

    here = str(os.path.dirname(sys.executable))
    return shutil.which("mpiexec", path=here) or shutil.which("mpiexec")


def auto_ranks(grains: int, cores: int | None = None) -> int:
    """The MPI ranks a run of a pile of ``grains`` grains uses by default on ``cores``
    cores (None: :func:`free_cores`): 2 when there are 2 cores, the pile has at least
    AUTO_RANKS_MIN_GRAINS grains and mpiexec is there, else 1."""
    cores = free_cores() if cores is None else cores
    if cores < 2 or grains < AUTO_RANKS_MIN_GRAINS or _mpiexec() is None:
        return 1
    return 2


def mpiexec_command(ranks: int, argv: list[str]) -> tuple[list[str], dict[str, str]]:
    """The mpiexec command line (from the mpich wheel, beside this Python) and the
    environment (libmpi on LD_LIBRARY_PATH) that run ``python -m lammps_heap ARGV`` on
    ``ranks`` MPI ranks."""
    from lammps_heap.errors import ConfigError

    mpiexec = _mpiexec()
    if mpiexec is None:
        raise ConfigError("{ranks|--ranks}", ranks, "needs mpiexec (pip install 'lammps[mpi]')")
    env = dict(os.environ)
    libs = lib_dir()
    if libs:
        env["LD_LIBRARY_PATH"] = os.pathsep.join(filter(None, [libs, env.get("LD_LIBRARY_PATH")]))
    return [mpiexec, "-n", str(ranks), sys.executable, "-m", "lammps_heap", *argv], env


def run_ranks(command: list[str], env: dict[str, str]) -> int:
    """Run mpiexec until its ranks end; returns its exit status.

    SIGINT and SIGTERM here are passed on to mpiexec, which passes them to every rank
    (each checkpoints and stops at the next block); mpiexec gets SIGTERM if this
    process dies (:func:`lammps_heap._children.die_with_parent`), so no rank outlives it.
    """
    import signal
    import subprocess
    import threading

    from lammps_heap._children import die_with_parent

    proc = subprocess.Popen(command, env=env, preexec_fn=die_with_parent(signal.SIGTERM))

    def forward(signum: int, frame: object) -> None:
        if proc.poll() is None:
            proc.send_signal(signum)

    main = threading.current_thread() is threading.main_thread()
    signals = (signal.SIGINT, signal.SIGTERM) if main else ()
    previous = {s: signal.signal(s, forward) for s in signals}
    try:
        return proc.wait()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
