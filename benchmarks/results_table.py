"""Print docs/RESULTS.md's tables from `dmmgan evaluate --json` reports.

    python benchmarks/results_table.py NAME=REPORT.json [NAME=REPORT.json ...]

Columns follow the DMMGAN paper's Table 2: APD, then pose and trajectory for ADE, FDE, MMADE
and MMFDE. A method with one sample (N = 1) has no APD or multimodal figures ("–").
"""

from __future__ import annotations

import json
import sys

COLUMNS = [("apd", "APD"), ("ade", "ADE pose"), ("ade_hip", "ADE traj"), ("fde", "FDE pose"),
           ("fde_hip", "FDE traj"), ("mmade", "MMADE pose"), ("mmade_hip", "MMADE traj"),
           ("mmfde", "MMFDE pose"), ("mmfde_hip", "MMFDE traj")]


def row(name: str, report: dict) -> str:
    metrics = report["metrics"]
    cells = [f"{metrics[key]:.3f}" if key in metrics else "–" for key, _ in COLUMNS]
    return f"| {name} | {report['num_samples']} | " + " | ".join(cells) + " |"


def main(arguments: list[str]) -> None:
    print("| method | N | " + " | ".join(title for _, title in COLUMNS) + " |")
    print("|---|---|" + "---|" * len(COLUMNS))
    for argument in arguments:
        name, _, path = argument.partition("=")
        with open(path) as file:
            print(row(name, json.load(file)))


if __name__ == "__main__":
    main(sys.argv[1:])
