"""Models that lie, refused before any parser or twin sees them.

Each hostile URDF is the shipped SCARA (urdf/scara.urdf) with one thing
changed, as a careful user or a hostile file would change it. Before the
safe XML pass each of these loaded a different robot (a NaN in an inertial
origin: that link massless), printed urdfdom's own lines, blamed something
else (inverted limits read as an infeasible reference) or killed the
process (a 10 000-link chain: SIGSEGV inside the parser).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from robust_ctrl.caps import MAX_JOINTS
from robust_ctrl.errors import (
    ConfigurationError,
    InconsistentModelError,
)
from robust_ctrl.model.robot_model import RobotModel

SCARA = Path(__file__).resolve().parents[1] / "urdf" / "scara.urdf"
SCRIPT = [sys.executable, "-m", "robust_ctrl.cli"]


def scara_text() -> str:
    return SCARA.read_text()


def replaced(text: str, old: str, new: str) -> str:
    """``text`` with the one occurrence of ``old`` replaced (it must be there)."""
    assert text.count(old) == 1, old
    return text.replace(old, new)


def link2(text: str, old: str, new: str) -> str:
    """``text`` with ``old`` replaced inside link2's element only."""
    start = text.index('<link name="link2">')
    end = text.index("</link>", start)
    return text[:start] + replaced(text[start:end], old, new) + text[end:]


def joint(text: str, name: str, old: str, new: str) -> str:
    """``text`` with ``old`` replaced inside joint ``name``'s element only."""
    start = text.index(f'<joint name="{name}"')
    end = text.index("</joint>", start)
    return text[:start] + replaced(text[start:end], old, new) + text[end:]


def chain(links: int) -> str:
    """A chain of ``links`` links joined by revolute joints, each with mass."""
    parts = ['<robot name="chain">', '<link name="l0"/>']
    for i in range(1, links):
        parts.append(
            f'<link name="l{i}"><inertial><mass value="1"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
            "</inertial></link>"
            f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
            f'<child link="l{i}"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>'
            '<limit lower="-1" upper="1" effort="10" velocity="1"/></joint>'
        )
    parts.append("</robot>")
    return "".join(parts)


def hostile_cases() -> dict[str, tuple[str, type[Exception], str]]:
    """Name -> (URDF text, the error it must raise, what the message says)."""
    text = scara_text()
    return {
        # today: the parser drops the whole <inertial>, the link is massless
        "nan_inertial_origin": (
            link2(
                text,
                '<inertial>\n      <origin xyz="0.2 0.0 0.0"',
                '<inertial>\n      <origin xyz="nan 0.0 0.0"',
            ),
            InconsistentModelError,
            "link 'link2' inertial/origin xyz: nan 0.0 0.0",
        ),
        # today: 13 lines of urdfdom and "principal moments [0 0 0]"
        "nan_inertia": (
            link2(text, 'ixx="0.087"', 'ixx="nan"'),
            InconsistentModelError,
            "link 'link2' inertial/inertia ixx: nan",
        ),
        "infinite_mass": (
            link2(text, 'mass value="12.0"', 'mass value="inf"'),
            InconsistentModelError,
            "link 'link2' inertial/mass value: inf",
        ),
        "overflowing_collision_size": (
            link2(
                text,
                '<collision name="link2_collision">\n      <geometry>\n'
                '        <box size="0.4 0.1 0.06"/>',
                '<collision name="link2_collision">\n      <geometry>\n'
                '        <box size="0.4 0.1 1e999"/>',
            ),
            InconsistentModelError,
            "link 'link2' collision/geometry/box size: 0.4 0.1 1e999",
        ),
        "nan_joint_origin": (
            joint(text, "joint2", 'rpy="0.0 -0.0 0.0"', 'rpy="0.0 -nan 0.0"'),
            InconsistentModelError,
            "joint 'joint2' origin rpy: 0.0 -nan 0.0",
        ),
        "nan_joint_axis": (
            joint(text, "joint2", 'axis xyz="0.0 0.0 1.0"', 'axis xyz="0.0 0.0 nan"'),
            InconsistentModelError,
            "joint 'joint2' axis xyz: 0.0 0.0 nan",
        ),
        "nan_limit": (
            joint(text, "joint2", 'upper="2.6"', 'upper="NaN"'),
            InconsistentModelError,
            "joint 'joint2' limit upper: NaN",
        ),
        "infinite_effort": (
            joint(text, "joint2", 'effort="100.0"', 'effort="Infinity"'),
            InconsistentModelError,
            "joint 'joint2' limit effort: Infinity",
        ),
        "nan_dynamics": (
            joint(text, "joint2", 'damping="5.0"', 'damping="nan"'),
            InconsistentModelError,
            "joint 'joint2' dynamics damping: nan",
        ),
        "nan_calibration": (
            joint(text, "joint2", "<dynamics", '<calibration rising="nan"/><dynamics'),
            InconsistentModelError,
            "joint 'joint2' calibration rising: nan",
        ),
        "infinite_safety_controller": (
            joint(
                text,
                "joint2",
                "<dynamics",
                '<safety_controller soft_lower_limit="-1" soft_upper_limit="1" '
                'k_position="-inf" k_velocity="1"/><dynamics',
            ),
            InconsistentModelError,
            "joint 'joint2' safety_controller k_position: -inf",
        ),
        # today: reported as an infeasible reference, never as the limits
        "inverted_limits": (
            joint(
                text, "joint2", 'lower="-2.6" upper="2.6"', 'lower="2.6" upper="-2.6"'
            ),
            InconsistentModelError,
            "joint 'joint2' has inverted limits: lower 2.6 > upper -2.6",
        ),
        "not_a_number": (
            link2(text, 'mass value="12.0"', 'mass value="twelve"'),
            ConfigurationError,
            "link 'link2' inertial/mass value: 'twelve' is not a number",
        ),
        "two_numbers_for_three": (
            link2(
                text,
                '<inertial>\n      <origin xyz="0.2 0.0 0.0"',
                '<inertial>\n      <origin xyz="0.2 0.0"',
            ),
            ConfigurationError,
            "link 'link2' inertial/origin xyz: '0.2 0.0' holds 2 numbers, not 3",
        ),
        # Python's float() takes these; urdfdom drops the whole <inertial>
        "underscored_number": (
            link2(text, 'mass value="12.0"', 'mass value="1_2.0"'),
            ConfigurationError,
            "link 'link2' inertial/mass value: '1_2.0' is not a number",
        ),
        "arabic_indic_digits": (
            link2(text, 'mass value="12.0"', 'mass value="\u0661\u0662"'),
            ConfigurationError,
            "link 'link2' inertial/mass value: '\u0661\u0662' is not a number",
        ),
        # today: SIGSEGV inside the URDF parser, nothing on stderr
        "ten_thousand_links": (
            chain(10_000),
            ConfigurationError,
            f"9999 joints, more than MAX_JOINTS = {MAX_JOINTS}",
        ),
    }


CASES = hostile_cases()


def test_the_untouched_scara_loads_and_the_chain_below_the_cap_too():
    # the baseline the hostile cases are built from is a valid model
    assert RobotModel.from_urdf_string(scara_text()).nv == 4
    # a chain of MAX_JOINTS joints is within the cap: counted, then parsed
    assert RobotModel.from_urdf_string(chain(MAX_JOINTS + 1)).nv == MAX_JOINTS


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_library_refuses_each_hostile_urdf_naming_it(case, tmp_path, capfd):
    text, error, message = CASES[case]
    path = tmp_path / f"{case}.urdf"
    path.write_text(text)
    for load in (
        lambda: RobotModel.from_urdf_string(text),
        lambda: RobotModel.from_urdf(path),
    ):
        with pytest.raises(error) as caught:
            load()
        assert message in str(caught.value)
    # refused in Python before urdfdom could print a line of its own
    out, err = capfd.readouterr()
    assert (out, err) == ("", "")


@pytest.mark.parametrize(
    "case",
    ["nan_inertial_origin", "nan_inertia", "inverted_limits", "ten_thousand_links"],
)
def test_the_command_line_gives_one_line_and_exit_2(case, tmp_path):
    text, _, message = CASES[case]
    path = tmp_path / f"{case}.urdf"
    path.write_text(text)
    result = subprocess.run(
        [*SCRIPT, "design", "--robot", str(path), "--duration", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert "--robot" in lines[0] and message in lines[0]
    assert result.stdout == ""
