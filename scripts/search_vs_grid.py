#!/usr/bin/env python3
"""Successive halving and Hyperband against the full grid of the same trials.

For each search seed, runs experiments/search_pendulum/search_pendulum_{halving,hyperband,
grid}_sSEED.json into one store (the grid continues the searches' paused trials), then
reads `farm report --search --format csv` of each and prints a Markdown table: the
compute each search spent against the full grid of its trials, the score its winner
reached at the full budget, the best full-budget score among the same trials, and the
winner's rank among them.

    scripts/search_vs_grid.py [--farm target/release/farm] [--db results/search_pendulum.sqlite]
                              [--seeds 0 1 2 3 4] [--jobs N]
"""

import argparse
import csv
import io
import subprocess
import sys


def farm_run(farm, manifest, db, jobs):
    command = [farm, "run", manifest, "--db", db, "--quiet"]
    if jobs:
        command += ["--jobs", str(jobs)]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)


def search_report(farm, db, sweep):
    """(trials rows, winner trial index) of `farm report --search` for one sweep."""
    text = subprocess.run(
        [farm, "report", "--search", "--db", db, "--sweep", sweep, "--format", "csv"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    # The CSV output is: a heading line, the rungs table, the trials table, two lines.
    blocks = [b for b in text.split("\n\n") if b.strip()]
    trials = list(csv.DictReader(io.StringIO(blocks[2])))
    return trials


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--farm", default="target/release/farm")
    parser.add_argument("--db", default="results/search_pendulum.sqlite")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--jobs", type=int, default=None)
    args = parser.parse_args()

    rows = []
    for seed in args.seeds:
        names = {k: f"search_pendulum_{k}_s{seed}" for k in ("halving", "hyperband", "grid")}
        for kind in ("halving", "hyperband", "grid"):
            farm_run(args.farm, f"experiments/search_pendulum/{names[kind]}.json", args.db, args.jobs)
        grid = search_report(args.farm, args.db, names["grid"])
        full = {t["key"]: float(t["score"]) for t in grid}
        full_budget = max(int(t["budget"]) for t in grid)
        for kind in ("halving", "hyperband"):
            trials = search_report(args.farm, args.db, names[kind])
            keys = [t["key"] for t in trials]
            missing = [k for k in keys if k not in full]
            if missing:
                sys.exit(f"{names[kind]}: trials {missing} are not in {names['grid']}")
            winner = next(t for t in trials if t["state"] == "winner")
            spent = sum(int(t["budget"]) for t in trials)
            grid_cost = full_budget * len(trials)
            scores = sorted((full[k] for k in keys), reverse=True)
            best = scores[0]
            won = full[winner["key"]]
            rank = 1 + sum(1 for s in scores if s > won)
            rows.append(
                (seed, kind, len(trials), spent, grid_cost, won, best, rank, scores)
            )

    print(
        "| search seed | method | trials | episodes given | of the full grid | winner's last-100 return | best of the same trials | winner's rank | gap to the best, % of the trials' range |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for seed, kind, n, spent, grid_cost, won, best, rank, scores in rows:
        spread = best - scores[-1]
        gap = 100.0 * (best - won) / spread if spread > 0 else 0.0
        print(
            f"| {seed} | {kind} | {n} | {spent} | {100.0 * spent / grid_cost:.1f} % | {won:.1f} | {best:.1f} | {rank} of {n} | {gap:.1f} |"
        )


if __name__ == "__main__":
    main()
