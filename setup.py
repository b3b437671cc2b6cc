"""Build of the optional compiled physics engine ``robust_ctrl._stepper``.

Everything else about the package is in pyproject.toml. The extension uses
Pinocchio header-only (headers from the ``libpinocchio`` and ``cmeel-eigen``
build requirements), so it needs a C++17 compiler and nothing else; where it
cannot be built the install still succeeds, with a warning, and the pure
Python engine runs everything (``robust_ctrl.physics.native_available``).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

from setuptools import Extension, setup


def cmeel_include() -> str | None:
    """The include folder of the cmeel prefix that holds Pinocchio and Eigen.

    pip's isolated build puts the build requirements on sys.path (not in the
    target environment), so that is where to look.
    """
    for entry in sys.path:
        include = Path(entry) / "cmeel.prefix" / "include"
        if (include / "pinocchio").is_dir() and (include / "eigen3").is_dir():
            return str(include)
    return None


def native_extensions() -> list[Extension]:
    """The compiled engine, or none (with a warning) without its headers."""
    include = cmeel_include()
    try:
        import pybind11
    except ImportError:
        include = None
    if include is None:
        warnings.warn(
            "robust_ctrl: the headers of libpinocchio, cmeel-eigen or pybind11 "
            "(build requirements) were not found; building without the native "
            "physics engine",
            stacklevel=1,
        )
        return []
    return [
        Extension(
            "robust_ctrl._stepper",
            sources=["robust_ctrl/_stepper.cpp"],
            include_dirs=[include, f"{include}/eigen3", pybind11.get_include()],
            define_macros=[
                # the limits Pinocchio's own CMake config exports for its variant
                ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
                ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
            ],
            # no fused multiply-add: the arithmetic must round as numpy's does;
            # OpenMP spreads the runs of a batch over threads
            extra_compile_args=[
                "-std=c++17",
                "-O3",
                "-ffp-contract=off",
                "-g0",
                "-fopenmp",
            ],
            extra_link_args=["-fopenmp"],
            language="c++",
            optional=True,
        )
    ]


setup(ext_modules=native_extensions())
