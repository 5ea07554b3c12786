#!/usr/bin/env python3
"""Per placement: mean [95% two-level bootstrap interval] (n seeds) of the task measure, one
column per source, as a Markdown table (docs/experiments.md's candidate tables).

Usage: placement_table.py [--pct] [--test] LABEL=GLOB [LABEL=GLOB ...]
GLOB matches one JSON per training seed: `gps-cli reproduce` job outcomes
(`DIR/jobs/*.json`, seed from the job) or `gps-cli eval` reports (`eval/*_seedS.json`, seed
from the name). The measure and the interval are `distribution_gate.py`'s. Test placements
are left out unless --test (settings are chosen on training and validation placements);
--pct prints fractions as percentages (the bottle's success). Standard library only."""

import glob
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from distribution_gate import MEASURE, mean, two_level_interval  # noqa: E402


def seed_of(path, outcome):
    if "job" in outcome:
        return outcome["job"]["seed"]
    return int(path.rsplit("seed", 1)[1].split(".")[0])


def load(pattern, with_test):
    """{(placement, split): {seed: [values]}} of the files matching `pattern`."""
    cells = {}
    paths = sorted(glob.glob(pattern))
    if not paths:
        sys.exit(f"placement_table.py: no file matches {pattern}")
    for path in paths:
        with open(path) as f:
            outcome = json.load(f)
        report = outcome.get("report", outcome)
        value = MEASURE[report["task"]]
        for p in report["placements"]:
            if p["split"] == "test" and not with_test:
                continue
            values = [value(s["measures"]) for s in p["samples"]]
            cells.setdefault((p["name"], p["split"]), {})[seed_of(path, outcome)] = values
    return cells


def main():
    flags = {a for a in sys.argv[1:] if a.startswith("--")}
    sources = [a.split("=", 1) for a in sys.argv[1:] if not a.startswith("--")]
    if not sources or any(len(s) != 2 for s in sources):
        sys.exit(__doc__)
    scale, digits = (100.0, 0) if "--pct" in flags else (1.0, 1)
    columns = [(label, load(pattern, "--test" in flags)) for label, pattern in sources]
    keys = []
    for _, cells in columns:
        keys += [k for k in cells if k not in keys]
    print("| placement | split | " + " | ".join(label for label, _ in columns) + " |")
    print("|---|---|" + "---|" * len(columns))
    for key in keys:
        row = []
        for _, cells in columns:
            by_seed = cells.get(key)
            if by_seed is None:
                row.append("—")
                continue
            m = mean([mean(v) for v in by_seed.values()])
            lo, hi = two_level_interval(by_seed)
            row.append(
                f"{scale * m:.{digits}f} [{scale * lo:.{digits}f}, {scale * hi:.{digits}f}]"
                f" (n={len(by_seed)})"
            )
        print(f"| {key[0]} | {key[1]} | " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
