#!/usr/bin/env python3
"""The distribution gate of a change that alters numbers (issue 28): for each task and
placement, the old build's two-level 95% bootstrap interval (seeds, then samples within a
seed, as `gps-cli reproduce` computes it) and whether the new build's mean lies inside it or
above it (better).

Usage: distribution_gate.py OLD_DIR NEW_DIR [--method ours] [--splits train]
OLD_DIR and NEW_DIR are `gps-cli reproduce` or `reproduce --sweep` output folders; their
`jobs/*.json` outcomes are read. The task measure: |rotation_deg| (valve, rotation from
centre), yellow_cm (abacus), success (bottle). Standard library only."""

import argparse
import glob
import json
import random
import sys

MEASURE = {
    "valve": lambda m: abs(m["rotation_deg"]),
    "abacus": lambda m: m["yellow_cm"],
    "bottle": lambda m: m["success"],
}


def load(folder, method, splits):
    """{(task, placement): {seed: [sample values]}} of `method` at `splits`."""
    cells = {}
    for path in sorted(glob.glob(f"{folder}/jobs/*.json")):
        with open(path) as f:
            outcome = json.load(f)
        job, report = outcome["job"], outcome.get("report")
        if job["method"] != method or report is None:
            continue
        value = MEASURE[job["task"]]
        for p in report["placements"]:
            if p["split"] not in splits:
                continue
            values = [value(s["measures"]) for s in p["samples"]]
            cells.setdefault((job["task"], p["name"]), {})[job["seed"]] = values
    return cells


def mean(xs):
    return sum(xs) / len(xs)


def two_level_interval(by_seed, resamples=2000, rng=None):
    """95% percentile interval of the mean under resampling seeds, then samples per seed."""
    rng = rng or random.Random(0)
    seeds = sorted(by_seed)
    means = []
    for _ in range(resamples):
        picked = [by_seed[rng.choice(seeds)] for _ in seeds]
        means.append(mean([mean([rng.choice(v) for _ in v]) for v in picked]))
    means.sort()
    return means[int(0.025 * resamples)], means[int(0.975 * resamples) - 1]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--method", default="ours")
    ap.add_argument("--splits", default="train", help="comma list of splits")
    args = ap.parse_args()
    splits = set(args.splits.split(","))
    old, new = load(args.old, args.method, splits), load(args.new, args.method, splits)
    failed = 0
    print("| task | placement | seeds | old mean [95% interval] | new mean [95% interval] | gate |")
    print("|---|---|---|---|---|---|")
    for key in sorted(old):
        if key not in new:
            continue
        seeds = sorted(set(old[key]) & set(new[key]))
        o = {s: old[key][s] for s in seeds}
        n = {s: new[key][s] for s in seeds}
        o_mean, n_mean = mean([mean(v) for v in o.values()]), mean([mean(v) for v in n.values()])
        o_lo, o_hi = two_level_interval(o)
        n_lo, n_hi = two_level_interval(n)
        verdict = "inside" if o_lo <= n_mean <= o_hi else ("better" if n_mean > o_hi else "WORSE")
        failed += verdict == "WORSE"
        print(
            f"| {key[0]} | {key[1]} | {len(seeds)} | {o_mean:.2f} [{o_lo:.2f}, {o_hi:.2f}] "
            f"| {n_mean:.2f} [{n_lo:.2f}, {n_hi:.2f}] | {verdict} |"
        )
    print(f"\n{failed} cell(s) below the old build's interval")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
