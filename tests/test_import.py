"""Start-up cost: heavy optional packages stay out until something needs them.

Each check runs in a fresh interpreter, since this test process has long
imported everything.
"""

import dataclasses
import json
import subprocess
import sys

import numpy as np

from robust_ctrl.robots.scara import TABLE_2, load_scara

#: Imported only to generate a URDF (yourdfpy, trimesh), plot, view, make a
#: data frame, run on Dask or search for a worst case (cma).
HEAVY = (
    "yourdfpy",
    "trimesh",
    "matplotlib",
    "meshcat",
    "pandas",
    "distributed",
    "cma",
)


def loaded_after(code: str) -> set[str]:
    """Which of HEAVY a fresh interpreter holds after running ``code``."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    )
    modules = set(json.loads(result.stdout.splitlines()[-1]))
    return {name for name in HEAVY if name in modules}


def test_the_probe_sees_a_heavy_import():
    # guards the probe itself: a heavy package imported is reported
    assert loaded_after("import yourdfpy") >= {"yourdfpy", "trimesh"}


def test_import_robust_ctrl_and_its_command_line_stays_light():
    assert loaded_after("import robust_ctrl") == set()
    assert loaded_after("import robust_ctrl.cli") == set()


def test_the_benchmarks_problem_loads_without_generating_a_urdf():
    code = "from robust_ctrl import PaperScenario\nPaperScenario().problem()"
    assert loaded_after(code) == set()


def test_other_parameters_still_generate_their_urdf():
    heavier = TABLE_2.scaled(mass=(2.0, 1.0, 1.0, 1.0))
    masses = [inertia.mass for inertia in load_scara(heavier).model.inertias[1:]]
    np.testing.assert_allclose(masses, heavier.masses, rtol=1e-15)
    masses = [inertia.mass for inertia in load_scara().model.inertias[1:]]
    np.testing.assert_allclose(masses, TABLE_2.masses, rtol=1e-15)


def test_table_2_under_another_gravity_reads_the_file_and_sets_the_gravity():
    moon = load_scara(dataclasses.replace(TABLE_2, gravity=1.62))
    np.testing.assert_array_equal(moon.model.gravity.linear, [0.0, 0.0, -1.62])
    code = (
        "import dataclasses\nfrom robust_ctrl.robots.scara import TABLE_2, "
        "load_scara\nload_scara(dataclasses.replace(TABLE_2, gravity=1.62))"
    )
    assert loaded_after(code) == set()


def _spin_count_seen(env_extra):
    """GOMP_SPINCOUNT in a fresh interpreter after ``import robust_ctrl``."""
    import os

    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY")
    }
    env.update(env_extra)
    program = "import os, robust_ctrl; print(os.environ.get('GOMP_SPINCOUNT'))"
    out = subprocess.run(
        [sys.executable, "-c", program],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    return out.stdout.strip()


def test_the_package_shortens_openmps_spin_unless_the_user_set_it():
    # libgomp reads it when Pinocchio loads it: the package sets it first
    assert _spin_count_seen({}) == "20000"
    assert _spin_count_seen({"GOMP_SPINCOUNT": "7"}) == "7"
    assert _spin_count_seen({"OMP_WAIT_POLICY": "active"}) == "None"
