"""``robust-ctrl urdf``: the SCARA of Table 2 written as a URDF file."""

from __future__ import annotations

import argparse

from robust_ctrl.cli.arguments import path
from robust_ctrl.cli.output_files import check_output, writing
from robust_ctrl.robots.scara import write_scara_urdf

SUMMARY = "write the SCARA URDF (Table 2)"
DESCRIPTION = """\
Write the SCARA of the paper's Table 2 as a URDF file to PATH (the same
text as urdf/scara.urdf) and print the path. Instant."""


def build(parser: argparse.ArgumentParser) -> None:
    """Add the file to write to the command's parser."""
    parser.add_argument("path", type=path, metavar="PATH", help="URDF file to write")


def run(args: argparse.Namespace) -> int:
    """Write the URDF to ``args.path`` and print the path.

    Returns:
        The exit status, 0.

    Raises:
        ConfigurationError: If the file cannot be written, naming PATH.
    """
    check_output(args.path, "PATH")
    with writing("PATH", args.path):
        print(write_scara_urdf(args.path))
    return 0
