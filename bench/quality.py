"""Quality benchmark: ``python bench/quality.py [--budget-s 271] [--methods all] [--json]``.

The same as ``savo bench --quality``: anneals the svVascularize baseline's tissue (or
``--tissue-file``/``--demo``) with the paper's method and each improvement under a time
budget, and prints best A_wv (C_w + C_v), C_s, uncovered voxels and A_o C_o against time,
beside the baseline tree rescored by the project's cost code. See docs/quality.md.
"""

import sys

from savo_gui.cli import main

sys.exit(main(["bench", "--quality", *sys.argv[1:]]))
