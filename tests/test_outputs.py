"""Outputs are checked without being touched, and written whole or not at all."""

import os

import pytest

from robust_ctrl.errors import ConfigurationError
from robust_ctrl.outputs import (
    atomic_write,
    check_output_file,
    check_output_folder,
    require,
)


def test_checking_a_file_leaves_an_existing_one_untouched(tmp_path):
    table = tmp_path / "campaign.csv"
    table.write_text("draw,iae\n0,1.5\n")
    before = table.stat()
    assert check_output_file(table, "--out") == table
    after = table.stat()
    assert table.read_text() == "draw,iae\n0,1.5\n"
    assert (after.st_size, after.st_mtime_ns) == (before.st_size, before.st_mtime_ns)
    # and the probe it wrote in the folder is gone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["campaign.csv"]


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d, "is a folder, not a file"),
        (lambda d: d / "missing" / "out.json", "does not exist"),
        (lambda d: d / "file.txt" / "out.json", "does not exist"),
    ],
)
def test_a_file_that_cannot_be_written_is_named_with_its_option(
    tmp_path, make, message
):
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(ConfigurationError, match=f"--json: .*{message}"):
        check_output_file(make(tmp_path), "--json")


def test_a_folder_is_created_and_a_file_in_its_place_refused(tmp_path):
    created = check_output_folder(tmp_path / "a" / "b", "--plot")
    assert created.is_dir()
    (tmp_path / "taken").write_text("x")
    with pytest.raises(ConfigurationError, match="--plot: cannot write in"):
        check_output_folder(tmp_path / "taken", "--plot")


def test_a_missing_extra_names_what_to_install():
    require("json", "plots", "--plot")
    with pytest.raises(
        ConfigurationError,
        match=r"--plot needs no_such_module_x: pip install 'robust_ctrl\[plots\]'",
    ):
        require("no_such_module_x", "plots", "--plot")


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "result.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_write(target) as handle:
        handle.write("half of the new")
        raise RuntimeError("the work failed mid-write")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.json"]


def test_a_written_file_keeps_the_mode_of_the_one_it_replaces(tmp_path):
    target = tmp_path / "result.json"
    with atomic_write(target) as handle:
        handle.write("first")
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
    target.chmod(0o640)
    with atomic_write(target) as handle:
        handle.write("second")
    assert target.read_text() == "second"
    assert target.stat().st_mode & 0o777 == 0o640
