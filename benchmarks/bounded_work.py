"""Peak memory and time of the requests that once scaled with the path, not the run.

Each case runs the command line in a fresh process and reads its peak
resident memory (``ru_maxrss`` of the child): a task-space circle at 1e-6
rad/s (one turn every 73 days: 9 TiB of knots when its period was solved)
and a line whose move takes a day (11 GB of inverse kinematics in a minute),
each in a run of 1 s on the SCARA; and a URDF chain of 10 000 links (a
SIGSEGV inside Pinocchio's parser), refused by the joint cap. The tests
(tests/test_bounded_work.py) count knots; this measures what that saves.

    python benchmarks/bounded_work.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCRIPT = [sys.executable, "-m", "robust_ctrl.cli"]
POSE = "pose=[0.5 1.0 -0.2 0]"


def chain(links: int) -> str:
    """A chain of ``links`` links joined by revolute joints."""
    parts = ['<robot name="chain">', '<link name="l0"/>']
    for i in range(1, links):
        parts.append(
            f'<link name="l{i}"><inertial><mass value="1"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
            "</inertial></link>"
            f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
            f'<child link="l{i}"/><axis xyz="0 0 1"/>'
            '<limit lower="-1" upper="1" effort="10" velocity="1"/></joint>'
        )
    return "".join([*parts, "</robot>"])


#: Runs its arguments as one child and prints its exit status and peak RSS
#: (kB): in a wrapper of its own, ru_maxrss of the children is that child's.
WRAPPER = (
    "import resource, subprocess, sys; "
    "r = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
    "print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); "
    "sys.stderr.write(r.stderr)"
)


def measure(argv: list[str]) -> tuple[int, float, float, str]:
    """(exit status, peak RSS in MB, wall time in s, last stderr line)."""
    start = time.perf_counter()
    result = subprocess.run(
        [sys.executable, "-c", WRAPPER, *SCRIPT, *argv], capture_output=True, text=True
    )
    took = time.perf_counter() - start
    status, peak = (int(word) for word in result.stdout.split())
    last = (result.stderr.strip().splitlines() or [""])[-1]
    return status, peak / 1024, took, last[:100]


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        urdf = Path(folder) / "chain.urdf"
        urdf.write_text(chain(10_000))
        cases = {
            "circle at 1e-6 rad/s, 1 s run": [
                "track",
                "--robot",
                "scara",
                "--duration",
                "1",
                "--controllers",
                "pd",
                "--path",
                f"circle,frame=tool0,radius=0.05,frequency=1e-6,{POSE}",
            ],
            "line of a day, 1 s run": [
                "track",
                "--robot",
                "scara",
                "--duration",
                "1",
                "--controllers",
                "pd",
                "--path",
                f"line,frame=tool0,displacement=[0.05 0 0],move_time=86400,{POSE}",
            ],
            "10 000-link URDF chain": ["design", "--robot", str(urdf)],
        }
        print(f"{'case':34} {'exit':>4} {'peak MB':>8} {'wall s':>7}  stderr")
        for name, argv in cases.items():
            status, peak, took, last = measure(argv)
            print(f"{name:34} {status:>4} {peak:>8.0f} {took:>7.2f}  {last}")


if __name__ == "__main__":
    main()
