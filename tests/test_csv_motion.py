"""The CSV motion reader: round trips, the time column, and errors that name what is wrong;
and the error of an unknown format, which lists every supported one."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from dmmgan.cli import main
from dmmgan.data import DataError, load_archive
from dmmgan.missing import MissingJointsWarning
from dmmgan.readers.csv import joint_columns, read_csv_motion, write_csv_motion
from dmmgan.synthetic import generate_synthetic_archive


@pytest.fixture(scope="module")
def walk() -> np.ndarray:
    archive = generate_synthetic_archive(subjects=("S1",), sequences_per_subject=1, frames=80)
    return archive["S1/Walking 1"]  # (80, 17, 3) at 50 Hz


def rewrite(path, edit) -> None:
    """Apply ``edit`` to the rows (header first) of the CSV file ``path``."""
    with open(path, newline="") as file:
        rows = list(csv.reader(file))
    edit(rows)
    with open(path, "w", newline="") as file:
        csv.writer(file).writerows(rows)


def test_round_trip(tmp_path, walk):
    path = tmp_path / "walk 2.csv"
    write_csv_motion(path, walk, fps=50.0)
    archive = load_archive(path)
    assert archive.fps == 50.0 and list(archive.sequences) == ["S9/walk 2"]
    assert archive.actions == ["walk"]
    np.testing.assert_allclose(archive.sequences["S9/walk 2"], walk, atol=1e-6)
    assert load_archive(path, subject="S11").subjects == ["S11"]


def test_without_a_time_column_the_rate_is_given(tmp_path, walk):
    path = tmp_path / "walk.csv"
    write_csv_motion(path, walk, fps=50.0)
    rewrite(path, lambda rows: [row.pop(0) for row in rows])  # drop the time column
    with pytest.raises(DataError, match="no 'time' column .seconds.; give the rows' frame rate"):
        load_archive(path)
    archive = load_archive(path, fps=25.0)
    assert archive.fps == 25.0 and len(archive.sequences["S9/walk"]) == 80


def test_jittery_times_are_resampled_at_their_median_rate(tmp_path, walk):
    times = np.arange(80) / 50.0 + np.random.default_rng(0).uniform(-0.002, 0.002, 80)
    times[0] = 0.0
    path = tmp_path / "walk.csv"
    write_csv_motion(path, walk, times=times)
    sequences, fps = read_csv_motion(path)
    joints = sequences["S9/walk"]
    assert 49.0 < fps < 51.0 and abs(len(joints) - 80) <= 2
    assert np.abs(joints[:70] - walk[:70]).max() < 0.02  # 2 ms of jitter at walking speed
    sequences, fps = read_csv_motion(path, fps=10.0)
    assert fps == 10.0 and len(sequences["S9/walk"]) == int(times[-1] * 10) + 1


def test_missing_unknown_and_repeated_columns_are_named(tmp_path, walk):
    path = tmp_path / "walk.csv"
    write_csv_motion(path, walk, fps=50.0)
    rewrite(path, lambda rows: [row.pop(joint_columns().index("LWrist_y") + 1) for row in rows])
    with pytest.raises(DataError, match=r"lacks the columns \['LWrist_y'\]; expected 'time'"):
        load_archive(path)
    write_csv_motion(path, walk, fps=50.0)
    rewrite(path, lambda rows: [row.append("Tail_x" if i == 0 else "0") for i, row in enumerate(rows)])
    with pytest.raises(DataError, match=r"unknown columns \['Tail_x'\]"):
        load_archive(path)
    write_csv_motion(path, walk, fps=50.0)
    rewrite(path, lambda rows: [row.append(row[1]) for row in rows])
    with pytest.raises(DataError, match=r"repeated columns \['Hip_x'\]"):
        load_archive(path)


def test_a_bad_cell_is_named_by_line_and_column(tmp_path, walk):
    path = tmp_path / "walk.csv"
    write_csv_motion(path, walk, fps=50.0)
    column = joint_columns().index("Hip_z") + 1

    def spoil(rows):
        rows[3][column] = "1.2.3"

    rewrite(path, spoil)
    with pytest.raises(DataError, match=r"line 4, column 'Hip_z': '1.2.3' is not a number"):
        load_archive(path)
    write_csv_motion(path, walk, fps=50.0)
    rewrite(path, lambda rows: rows[5].pop())
    with pytest.raises(DataError, match="line 6: 51 cells for 52 columns"):
        load_archive(path)
    write_csv_motion(path, walk, fps=50.0)
    rewrite(path, lambda rows: rows.__setitem__(9, [rows[9][0], "inf", *rows[9][2:]]))
    with pytest.raises(DataError, match="line 10, column 'Hip_x': 'inf' is not a finite number"):
        load_archive(path)


def test_empty_cells_are_missing_joints_and_filled(tmp_path, walk):
    path = tmp_path / "walk.csv"
    write_csv_motion(path, walk, fps=50.0)
    column = joint_columns().index("LElbow_x") + 1

    def lose(rows):
        rows[20][column] = ""
        rows[21][column] = "nan"

    rewrite(path, lose)
    with pytest.warns(MissingJointsWarning, match="filled 2 missing joint positions"):
        joints = load_archive(path).sequences["S9/walk"]
    assert np.abs(joints - walk).max() < 0.01


def test_data_info_reads_a_csv(tmp_path, capsys):
    walk = generate_synthetic_archive(subjects=("S1",), sequences_per_subject=1, frames=200)
    path = tmp_path / "walk.csv"
    write_csv_motion(path, walk["S1/Walking 1"], fps=50.0)
    main(["data", "info", str(path)])
    out = capsys.readouterr().out
    assert "200 at 50 Hz" in out and "subjects:  S9" in out and "actions:   walk" in out
    # 200 frames at 50 Hz are 40 at 10 FPS: dmmgan's 25-frame windows start at 0, 5 and 10.
    assert "dmmgan (10 FPS, 5->20, N=10): train 0; val 0; test 3" in out


def test_an_unknown_format_lists_every_supported_one(tmp_path):
    path = tmp_path / "motion.txt"
    path.write_text("Hip_x,Hip_y\n1,2\n")
    with pytest.raises(DataError) as error:
        load_archive(path)
    for supported in ("the flat motion archive", "VideoPose3D's data_3d_h36m.npz", "a .csv",
                      "the .json of the ZED SDK's body tracking export", "'synthetic'"):
        assert supported in str(error.value)
