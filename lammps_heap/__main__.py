import sys

try:
    from lammps_heap.cli import main
except KeyboardInterrupt:  # Ctrl-C while the command starts (cli.main handles the rest)
    print("lammps-heap: interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
