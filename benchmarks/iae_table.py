"""Print the paper's Table 3 beside ours: ``python benchmarks/iae_table.py --help``.

Same as the console command ``robust-ctrl benchmark``.
"""

import sys

from robust_ctrl.cli.main import main

if __name__ == "__main__":
    sys.exit(main(["benchmark", *sys.argv[1:]]))
