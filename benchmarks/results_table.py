"""Print docs/RESULTS.md's tables from `dmmgan evaluate --json` reports.

    python benchmarks/results_table.py [--pose] NAME=REPORT.json [NAME=REPORT.json ...]

Columns follow the DMMGAN paper: Table 2 (the default) has APD, then pose and trajectory for
ADE, FDE, MMADE and MMFDE; Table 1 (`--pose`) has the pose columns only. A method with one
sample (N = 1) has no APD or multimodal figures ("–").
"""

from __future__ import annotations

import argparse
import json

FULL = [("apd", "APD"), ("ade", "ADE pose"), ("ade_hip", "ADE traj"), ("fde", "FDE pose"),
        ("fde_hip", "FDE traj"), ("mmade", "MMADE pose"), ("mmade_hip", "MMADE traj"),
        ("mmfde", "MMFDE pose"), ("mmfde_hip", "MMFDE traj")]
POSE = [("apd", "APD"), ("ade", "ADE"), ("fde", "FDE"), ("mmade", "MMADE"), ("mmfde", "MMFDE")]


def row(name: str, report: dict, columns: list[tuple[str, str]]) -> str:
    metrics = report["metrics"]
    cells = [f"{metrics[key]:.3f}" if key in metrics else "–" for key, _ in columns]
    return f"| {name} | {report['num_samples']} | " + " | ".join(cells) + " |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pose", action="store_true", help="Table 1: pose columns only")
    parser.add_argument("reports", nargs="+", metavar="NAME=REPORT.json")
    args = parser.parse_args()
    columns = POSE if args.pose else FULL
    print("| method | N | " + " | ".join(title for _, title in columns) + " |")
    print("|---|---|" + "---|" * len(columns))
    for argument in args.reports:
        name, _, path = argument.partition("=")
        with open(path) as file:
            print(row(name, json.load(file), columns))


if __name__ == "__main__":
    main()
