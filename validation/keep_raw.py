"""Keep the raw data of a sweep store's finished points, compressed, for the commit.

    python validation/keep_raw.py validation/store/replicas [STORE ...]

For every point of the store whose run is finished and whose LAMMPS files are still on
this machine (profiles.dat, grains.dump), write raw/profiles.dat.xz (every profile block)
and raw/grains.dump.xz (the averaging window's snapshots, reduced to the columns the
analysis reads): lammps_heap.rundir.raw.pack, after analysing the point (the tanh fit on
the projected disc sum, as the rest of the study). Then re-analyse the point from the archives
alone (a copy without LAMMPS's files, as a fresh clone has it) and check that it gives the
point's analysis.json, number for number; print the sizes. Points already packed are
checked again, not packed again. Exit 1 if a check fails.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

from lammps_heap import rundir
from lammps_heap.analysis import analyze_run_dir
from lammps_heap.rundir import raw

# The validation study fits the projected disc sum, the only 2D fraction the points
# committed before raw data were kept have (REPORT.md, "Solid fraction").
SOLID_FRACTION = "projected"
LIVE = ("*.dat", "*.dump", "*.restart", "checkpoint.*", "log.lammps", "restart.*.lmp", "run.lock")


def check(point: Path) -> bool:
    """Whether the point's archives alone give its analysis.json."""
    stored = rundir.read_json(point / "analysis.json")
    if stored is None:
        print(f"  {point.name}: no analysis.json to check against", file=sys.stderr)
        return False
    with tempfile.TemporaryDirectory() as tmp:
        clone = Path(tmp) / point.name
        shutil.copytree(point, clone, ignore=shutil.ignore_patterns(*LIVE))
        again = analyze_run_dir(clone, solid_fraction=SOLID_FRACTION).to_dict()
    again["source"] = stored["source"]
    same = json.loads(json.dumps(again)) == stored
    if not same:
        diff = [k for k in stored if again.get(k) != stored.get(k)]
        print(f"  {point.name}: the archives give another analysis ({diff})", file=sys.stderr)
    return same


def keep(store: Path) -> bool:
    ok = True
    for point in sorted((store / "points").glob("*")):
        summary = rundir.read_json(point / rundir.SUMMARY) or {}
        window = (summary.get("steps") or {}).get("averaging_window")
        if summary.get("status") != "done" or not window:
            continue
        archives = [point / a for a in raw.ARCHIVES.values()]
        packed = all(a.exists() for a in archives)
        if (point / raw.PROFILES).exists() and not packed:
            analysis = rundir.read_json(point / "analysis.json") or {}
            if analysis.get("schema") != 2 or analysis.get("phi_column") != "phi_projected":
                analyze_run_dir(point, solid_fraction=SOLID_FRACTION).save(point)
            sizes = raw.pack(point, (int(window[0]), int(window[1])))
            packed = ", ".join(f"{k} {v / 1e6:.2f} MB" for k, v in sizes.items())
            print(f"{point}: packed {packed}")
        elif not packed:
            print(f"{point}: no raw data on this machine and none archived", file=sys.stderr)
            continue
        good = check(point)
        print(f"{point}: archives give analysis.json: {'yes' if good else 'NO'}")
        ok &= good
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stores", nargs="+", type=Path)
    args = parser.parse_args(argv)
    ok = True
    for store in args.stores:
        ok &= keep(store)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
