"""Engine speed benchmark: ``python bench/engine.py [--json] [--n-end N] [--steps S]``.

The same as ``savo bench``; prints steps/s over a whole schedule, the initialisation time,
peak memory and a full-recomputation baseline.
"""

import sys

from savo_gui.cli import main

sys.exit(main(["bench", *sys.argv[1:]]))
