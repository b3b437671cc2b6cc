"""``python -m robust_ctrl.cli``: the command line ``robust-ctrl``."""

import sys

from robust_ctrl.cli.main import main

sys.exit(main())
