"""Parameter sweeps: a grid of points, a hash-addressed store, Dask execution, results.

- :mod:`~lammps_heap.sweep.grid`: a sweep file's points, each a validated configuration
  with a hash (:func:`load_sweep`);
- :mod:`~lammps_heap.sweep.store`: one run directory per point, named by its hash, and
  index.json (after signac);
- :mod:`~lammps_heap.sweep.execution`: one run process per point as a Dask task, on this
  machine's cores or a cluster (:func:`run_sweep`);
- :mod:`~lammps_heap.sweep.results`: every finished point analysed into results tables
  and the straight lines across angles (:class:`SweepResults`);
- :mod:`~lammps_heap.sweep.figures`: the paper's figures of a sweep.
"""

from __future__ import annotations

from lammps_heap.analysis.stats import ReplicaMean, combine_replicas
from lammps_heap.sweep.execution import (
    LOCK_WAIT_S,
    SweepReport,
    check_scheduler_address,
    execute_jobs,
    run_point_process,
    run_point_task,
    run_sweep,
    running_points,
    stop_children,
)
from lammps_heap.sweep.figures import (
    FIGURES,
    NOTES,
    plot_l_nu_vs_tan_theta,
    plot_lambda_vs_h,
    plot_sweep,
    sweep_series,
)
from lammps_heap.sweep.grid import (
    REPLICAS,
    SEED,
    THETA,
    Sweep,
    SweepAnalysis,
    SweepPoint,
    config_hash,
    load_sweep,
    sweep_from_dict,
)
from lammps_heap.sweep.results import (
    COMBINED_CSV,
    PARAMETERS,
    QUANTITIES,
    RELATIONS,
    RELATIONS_CSV,
    RESULTS_CSV,
    RESULTS_PARQUET,
    SweepResults,
    analyse_point,
    check_stored_results,
    combined_table,
    gather_results,
    parameter_columns,
    relation_groups,
    relations_table,
    results_table,
    rows_with,
)
from lammps_heap.sweep.store import (
    CHILD_LOG,
    FINISHED_OK,
    INDEX,
    POINT_JSON,
    POINTS_DIR,
    Job,
    adopt_older_points,
    plan_jobs,
    point_command,
    point_dir,
    prepare_store,
    read_index,
    stored,
    stored_status,
    write_index,
)

__all__ = [
    "CHILD_LOG",
    "COMBINED_CSV",
    "FIGURES",
    "FINISHED_OK",
    "INDEX",
    "LOCK_WAIT_S",
    "NOTES",
    "PARAMETERS",
    "POINTS_DIR",
    "POINT_JSON",
    "QUANTITIES",
    "RELATIONS",
    "RELATIONS_CSV",
    "REPLICAS",
    "RESULTS_CSV",
    "RESULTS_PARQUET",
    "SEED",
    "THETA",
    "Job",
    "ReplicaMean",
    "Sweep",
    "SweepAnalysis",
    "SweepPoint",
    "SweepReport",
    "SweepResults",
    "adopt_older_points",
    "analyse_point",
    "check_scheduler_address",
    "check_stored_results",
    "combine_replicas",
    "combined_table",
    "config_hash",
    "execute_jobs",
    "gather_results",
    "load_sweep",
    "parameter_columns",
    "plan_jobs",
    "plot_l_nu_vs_tan_theta",
    "plot_lambda_vs_h",
    "plot_sweep",
    "point_command",
    "point_dir",
    "prepare_store",
    "read_index",
    "relation_groups",
    "relations_table",
    "results_table",
    "rows_with",
    "run_point_process",
    "run_point_task",
    "run_sweep",
    "running_points",
    "stop_children",
    "stored",
    "stored_status",
    "sweep_from_dict",
    "sweep_series",
    "write_index",
]
