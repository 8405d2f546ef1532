import sys

from lammps_heap.cli import main

sys.exit(main())
