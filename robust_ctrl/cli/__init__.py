"""The command line ``robust-ctrl``."""

from robust_ctrl.cli.main import main

__all__ = ["main"]
