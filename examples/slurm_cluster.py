"""A Dask cluster on SLURM for `lammps-heap sweep --scheduler` (needs dask-jobqueue).

One SLURM job per Dask worker, one single-threaded worker per job: each job runs one
point at a time, on ``--ranks`` cores (``lammps-heap sweep --ranks N`` runs each point on
N MPI ranks; 1 for the paper's piles, more for large ones). The store (the sweep's
``--out``) must be on a filesystem that the login node and every compute node see.

    python examples/slurm_cluster.py --jobs 48 --walltime 48:00:00 &   # prints the address
    lammps-heap sweep examples/sweep-paper.toml --out /shared/sweep-paper \\
        --scheduler tcp://login01:8786

    python examples/slurm_cluster.py --print-job-script        # what sbatch would get

A job that reaches its walltime gets SIGTERM: its point checkpoints and stops, the
scheduler gives the task to another worker, which resumes it from that checkpoint.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from typing import Any


def make_cluster(
    *,
    ranks: int = 1,
    memory: str = "2GB",
    walltime: str = "48:00:00",
    python: str = sys.executable,
    account: str | None = None,
    queue: str | None = None,
    port: int = 8786,
    **kwargs: Any,
):
    """A SLURMCluster whose every job is one single-threaded Dask worker on ``ranks``
    cores (``--cpus-per-task``), with the environment that has lammps-heap installed
    (``python``). Nothing is submitted until ``cluster.scale(jobs=N)``."""
    from dask_jobqueue import SLURMCluster

    return SLURMCluster(
        cores=1,  # Dask threads per job: one point at a time
        processes=1,
        job_cpu=ranks,  # cores SLURM gives the job: the point's MPI ranks
        memory=memory,
        walltime=walltime,
        python=python,
        account=account,
        queue=queue,
        scheduler_options={"port": port, "dashboard_address": None},
        **kwargs,
    )


def job_script(**options: Any) -> str:
    """The batch script every job gets (for a look before submitting anything)."""
    cluster = make_cluster(port=0, **options)
    try:
        return cluster.job_script()
    finally:
        cluster.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=8, help="SLURM jobs (Dask workers)")
    parser.add_argument("--ranks", type=int, default=1, help="cores per job (MPI ranks)")
    parser.add_argument("--memory", default="2GB", help="memory per job")
    parser.add_argument("--walltime", default="48:00:00")
    parser.add_argument("--account")
    parser.add_argument("--queue")
    parser.add_argument("--print-job-script", action="store_true",
                        help="print the batch script and exit (submits nothing)")  # fmt: skip
    args = parser.parse_args(argv)
    options = dict(ranks=args.ranks, memory=args.memory, walltime=args.walltime,
                   account=args.account, queue=args.queue)  # fmt: skip
    if args.print_job_script:
        print(job_script(**options))
        return 0
    cluster = make_cluster(**options)
    cluster.scale(jobs=args.jobs)
    print(f"scheduler at {cluster.scheduler_address}: give it to lammps-heap sweep --scheduler")
    with contextlib.suppress(KeyboardInterrupt, EOFError):
        input("press Enter (or Ctrl-C) to stop the cluster\n")
    cluster.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
