"""Smoke check of an installed robust_ctrl wheel (run by .ci/run, outside the tree).

The wheel must have brought its compiled engine and everything beside it:
the extension loads from site-packages (not the source tree), with the
OpenMP runtime bundled in the wheel, its stub and C++ sources beside it;
a short batch of the paper's runs on two threads is the Python engine's,
bit for bit.

Usage: ``python wheel_check.py SOURCE_TREE``; exit 1 with one line per failure.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

import robust_ctrl
from robust_ctrl.native import native_available
from robust_ctrl.paper.scenario import PaperScenario

#: The laws of the compared batch: each has a compiled twin.
LAWS = ("pd_smc", "smc_sgn", "computed_torque", "adaptive_additive")


def loaded_openmp() -> list[str]:
    """Paths of the OpenMP runtimes mapped into this process."""
    maps = Path("/proc/self/maps").read_text().splitlines()
    return sorted({line.split()[-1] for line in maps if "libgomp" in line})


def package_of() -> Path:
    """The folder robust_ctrl was imported from."""
    return Path(robust_ctrl.__file__).resolve().parent


def failures(source: Path) -> list[str]:
    """What is wrong with the installed package, one sentence each.

    Args:
        source: The source tree the wheel was built from.

    Returns:
        An empty list when the wheel is sound.
    """
    package = package_of()
    if package.is_relative_to(source):
        return [f"robust_ctrl was imported from the source tree ({package})"]
    if not native_available():
        return ["native_available() is false: the wheel's extension did not load"]
    problems = []
    native = package / "native"
    for name in ("_stepper.pyi", "law.hpp", "module.cpp"):
        if not (native / name).is_file():
            problems.append(f"{name} is missing beside the extension in {native}")
    problem = PaperScenario(duration=0.2).problem()
    with warnings.catch_warnings():
        # the paper's period is above PD-SMC's hold limit, which it says; the
        # check is about the bits, the same on both engines
        warnings.simplefilter("ignore")
        python = problem.run_many(LAWS, engine="python")
        compiled = problem.run_many(LAWS, engine="native", threads=2)
    for law, a, b in zip(LAWS, python, compiled, strict=True):
        if not (b.engine == "native" and b.compiled):
            problems.append(f"{law} did not run compiled (engine {b.engine})")
        for field in ("q", "dq", "tau"):
            if not np.array_equal(getattr(a, field), getattr(b, field)):
                problems.append(f"{law}: the compiled {field} is not the Python one")
    runtimes = loaded_openmp()
    bundled = [path for path in runtimes if f"{package.name}.libs" in path]
    if len(bundled) != 1:
        problems.append(f"the OpenMP runtime is not the wheel's own: {runtimes}")
    return problems


def main() -> int:
    """Check the installed package against the tree named on the command line."""
    if len(sys.argv) != 2:
        print("usage: wheel_check.py SOURCE_TREE", file=sys.stderr)
        return 2
    found = failures(Path(sys.argv[1]).resolve())
    for line in found:
        print(f"wheel check: {line}", file=sys.stderr)
    if not found:
        print(f"wheel check: {package_of()} runs compiled, as the Python engine")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
