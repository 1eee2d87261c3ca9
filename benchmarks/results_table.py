"""Print docs/RESULTS.md's tables from `dmmgan evaluate --json` reports.

    python benchmarks/results_table.py [--pose] NAME=REPORT.json [NAME=REPORT.json ...]

Columns follow the DMMGAN paper: Table 2 (the default) has APD, then pose and trajectory for
ADE, FDE, MMADE and MMFDE; Table 1 (`--pose`) has the pose columns only. Both end with the
realism columns of docs/EVALUATION.md: limb stretch, the implausible share at 1 s and 2 s and
the off-floor share at 2 s (in %), and the effective number of samples. "n/a": not applicable to a method with one sample
(N = 1: APD, the multimodal figures, eff. N); "–": not in the report (e.g. `--no-realism`).
"""

from __future__ import annotations

import argparse
import json

FULL = [("apd", "APD"), ("ade", "ADE pose"), ("ade_hip", "ADE traj"), ("fde", "FDE pose"),
        ("fde_hip", "FDE traj"), ("mmade", "MMADE pose"), ("mmade_hip", "MMADE traj"),
        ("mmfde", "MMFDE pose"), ("mmfde_hip", "MMFDE traj")]
POSE = [("apd", "APD"), ("ade", "ADE"), ("fde", "FDE"), ("mmade", "MMADE"), ("mmfde", "MMFDE")]
REALISM = [("limb_stretch", "stretch"), ("implausible@1s", "impl@1s"), ("implausible@2s", "impl@2s"),
           ("off_floor@2s", "floor@2s"), ("jump", "jump"), ("effective_samples", "eff. N")]
PERCENT = {"limb_stretch", "implausible@1s", "implausible@2s", "off_floor@2s", "jump"}
# Not per window, so not in a report's "not_applicable": it needs N > 1.
NEEDS_SAMPLES = {"effective_samples"}


def cell(report: dict, key: str) -> str:
    metrics = report["metrics"]
    if key in metrics:
        if key in PERCENT:
            return f"{100 * metrics[key]:.1f}%"
        return f"{metrics[key]:.2f}" if key in NEEDS_SAMPLES else f"{metrics[key]:.3f}"
    if key in report.get("not_applicable", ()) or (key in NEEDS_SAMPLES and report["num_samples"] == 1):
        return "n/a"
    return "–"


def row(name: str, report: dict, columns: list[tuple[str, str]]) -> str:
    cells = [cell(report, key) for key, _ in columns]
    return f"| {name} | {report['num_samples']} | " + " | ".join(cells) + " |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pose", action="store_true", help="Table 1: pose columns only")
    parser.add_argument("reports", nargs="+", metavar="NAME=REPORT.json")
    args = parser.parse_args()
    columns = (POSE if args.pose else FULL) + REALISM
    print("| method | N | " + " | ".join(title for _, title in columns) + " |")
    print("|---|---|" + "---|" * len(columns))
    for argument in args.reports:
        name, _, path = argument.partition("=")
        with open(path) as file:
            print(row(name, json.load(file), columns))


if __name__ == "__main__":
    main()
