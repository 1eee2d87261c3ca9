"""CSV motion: one row a frame, three columns a joint.

The layout (the stdlib ``csv`` module's default dialect: commas, optional quotes):

- a header row naming the columns, in any order;
- ``time`` (optional): the frame's time in seconds, strictly increasing. Without it the rows
  are taken to be uniform at ``fps`` (``--fps``), which is then required;
- ``<joint>_x``, ``<joint>_y``, ``<joint>_z`` for every joint of the skeleton, named as in
  its ``joint_names`` (for :data:`~dmmgan.skeleton.H36M_17`: ``Hip_x``, ``Hip_y``, ``Hip_z``,
  ``RHip_x``, ... ``RWrist_z``): global positions in metres, z up.

A missing column, an unknown or repeated one, a row of the wrong length and a cell that is no
finite number are errors that name the line and the column. An empty cell or ``nan`` is a
missing coordinate: that joint is filled from the neighbouring frames
(:func:`dmmgan.missing.fill_missing_joints`). With a ``time`` column the frames are resampled
onto a uniform grid at ``fps``, by default the median rate of the times
(:func:`dmmgan.resample.resample_uniform`); frames already uniform come back as they are.

>>> import tempfile
>>> path = Path(tempfile.mkdtemp()) / "walk.csv"
>>> joints = np.zeros((3, 17, 3)); joints[..., 2] = np.arange(17) * 0.1
>>> write_csv_motion(path, joints, fps=50.0)
>>> sequences, fps = read_csv_motion(path)
>>> list(sequences), sequences["S9/walk"].shape, fps
(['S9/walk'], (3, 17, 3), 50.0)
"""

from __future__ import annotations

import csv
import math
import warnings
from pathlib import Path

import numpy as np

from dmmgan.data import DataError
from dmmgan.missing import MissingJointsWarning, fill_missing_joints
from dmmgan.resample import median_rate, resample_uniform
from dmmgan.skeleton import H36M_17, Skeleton

TIME_COLUMN = "time"
AXES = ("x", "y", "z")


def joint_columns(skeleton: Skeleton = H36M_17) -> list[str]:
    """The coordinate columns ``["Hip_x", "Hip_y", "Hip_z", "RHip_x", ...]``, joint by joint."""
    return [f"{joint}_{axis}" for joint in skeleton.joint_names for axis in AXES]


def read_csv_motion(path: str | Path, *, skeleton: Skeleton = H36M_17, subject: str = "S9",
                    fps: float | None = None) -> tuple[dict[str, np.ndarray], float]:
    """A CSV file of the layout above -> ``({"<subject>/<file stem>": (T, J, 3)}, fps)``, one
    sequence in metres, z up (by default the test subject S9, so that ``evaluate`` and
    ``data info`` count it as test data)."""
    path = Path(path)
    name = repr(str(path))
    with open(path, newline="", encoding="utf-8") as file:
        rows = csv.reader(file)
        header = next(rows, None)
        if header is None:
            raise DataError(f"{name} is empty; expected a header row and one row a frame")
        header = [column.strip() for column in header]
        columns = _check_header(name, header, skeleton)
        values = []
        for line, row in enumerate(rows, start=2):
            if not row:
                continue
            if len(row) != len(header):
                raise DataError(f"{name}, line {line}: {len(row)} cells for {len(header)} columns")
            values.append([_number(name, line, header[index], row[index]) for index in columns])
    if not values:
        raise DataError(f"{name} has a header but no frames")
    table = np.array(values, dtype=np.float64)  # (T, 1 + 3J) or (T, 3J)
    joints = table[:, -3 * skeleton.num_joints:].reshape(len(table), skeleton.num_joints, 3)
    missing = int(np.isnan(joints).any(-1).sum())
    try:
        joints = fill_missing_joints(joints, name=name)
    except ValueError as error:
        raise DataError(str(error)) from error
    if missing:
        warnings.warn(f"{name}: filled {missing} missing joint positions from the neighbouring "
                      "frames", MissingJointsWarning, stacklevel=2)
    if TIME_COLUMN in header:
        times = table[:, 0]
        try:
            measured = median_rate(times)  # also checks that the times increase
        except ValueError as error:
            raise DataError(f"{name}, column {TIME_COLUMN!r}: {error}") from error
        rate = fps if fps is not None else measured
        joints = resample_uniform(times, joints, rate)
    elif fps is None:
        raise DataError(f"{name} has no {TIME_COLUMN!r} column (seconds); give the rows' frame "
                        "rate (fps=, --fps)")
    else:
        rate = fps
    return {f"{subject}/{path.stem}": joints}, float(rate)


def _check_header(name: str, header: list[str], skeleton: Skeleton) -> list[int]:
    """The indices of the time column (if any), then of the joint columns in skeleton order."""
    expected = joint_columns(skeleton)
    repeated = sorted({column for column in header if header.count(column) > 1})
    if repeated:
        raise DataError(f"{name}: repeated columns {repeated}")
    missing = [column for column in expected if column not in header]
    if missing:
        raise DataError(f"{name} lacks the columns {missing}; expected {TIME_COLUMN!r} "
                        f"(optional, seconds) and <joint>_x, _y, _z for the joints of "
                        f"{skeleton.name!r}: {', '.join(skeleton.joint_names)}")
    unknown = [column for column in header if column not in expected and column != TIME_COLUMN]
    if unknown:
        raise DataError(f"{name} has unknown columns {unknown}; expected only {TIME_COLUMN!r} "
                        f"and <joint>_x, _y, _z for the joints of {skeleton.name!r}")
    time = [header.index(TIME_COLUMN)] if TIME_COLUMN in header else []
    return time + [header.index(column) for column in expected]


def _number(name: str, line: int, column: str, cell: str) -> float:
    """A cell's value; empty or ``nan``: NaN (missing)."""
    text = cell.strip()
    if not text:
        return math.nan
    try:
        value = float(text)
    except ValueError:
        raise DataError(f"{name}, line {line}, column {column!r}: {cell!r} is not a number") from None
    if math.isinf(value) or (column == TIME_COLUMN and math.isnan(value)):
        raise DataError(f"{name}, line {line}, column {column!r}: {cell!r} is not a finite number")
    return value


def write_csv_motion(path: str | Path, joints: np.ndarray, *, skeleton: Skeleton = H36M_17,
                     fps: float | None = None, times: np.ndarray | None = None) -> None:
    """Write ``joints (T, J, 3)`` in metres, z up, as a CSV file of the layout above, with a
    ``time`` column: ``times (T,)`` in seconds, or ``k / fps``."""
    joints = np.asarray(joints)
    if joints.ndim != 3 or joints.shape[1:] != (skeleton.num_joints, 3):
        raise ValueError(f"joints have shape {joints.shape}; expected (T, {skeleton.num_joints}, 3)")
    if times is None:
        if fps is None:
            raise ValueError("give the frames' times (seconds) or their rate fps")
        times = np.arange(len(joints)) / fps
    with open(path, "w", newline="", encoding="utf-8") as file:
        writer = csv.writer(file)
        writer.writerow([TIME_COLUMN, *joint_columns(skeleton)])
        for time, frame in zip(np.asarray(times, dtype=np.float64), joints):
            writer.writerow([repr(float(time)), *(repr(float(value)) for value in frame.reshape(-1))])
