#!/usr/bin/env python3
"""Successive halving and Hyperband against the full grid of the same trials.

For each search seed, runs experiments/search_FAMILY/search_FAMILY_{halving,hyperband,
grid}_sSEED.json into one store (the grid continues the searches' paused trials), then
reads `farm report --search --format csv` of each and prints a Markdown table: the
compute each search spent against the full grid of its trials, the score its winner
reached at the full budget, the best full-budget score among the same trials, and the
winner's rank among them. FAMILY is `pendulum` (PPO on Pendulum-v1) or `synthetic` (the
fake learner of crates/learn/src/algo/synthetic.rs, whose optimum is known): for it the
table also gives the plateau each winner's values lead to and the best plateau among
the trials, from the learner's formula.

    scripts/search_vs_grid.py [--family pendulum|synthetic] [--farm target/release/farm]
                              [--db results/search_FAMILY.sqlite] [--seeds 0 1 2 3 4] [--jobs N]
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


# The synthetic learner's plateau (crates/learn/src/algo/synthetic.rs: PEAK, SCALE,
# X_OPT, Y_OPT).
def synthetic_plateau(trial):
    x, y = float(trial["synthetic.x"]), float(trial["synthetic.y"])
    return 100.0 - 100.0 * ((x - 0.3) ** 2 + (y + 0.2) ** 2)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", choices=["pendulum", "synthetic"], default="pendulum")
    parser.add_argument("--farm", default="target/release/farm")
    parser.add_argument("--db", default=None, help="default: results/search_FAMILY.sqlite")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--jobs", type=int, default=None)
    args = parser.parse_args()
    family = args.family
    db = args.db or f"results/search_{family}.sqlite"

    rows = []
    for seed in args.seeds:
        names = {k: f"search_{family}_{k}_s{seed}" for k in ("halving", "hyperband", "grid")}
        for kind in ("halving", "hyperband", "grid"):
            farm_run(args.farm, f"experiments/search_{family}/{names[kind]}.json", db, args.jobs)
        grid = search_report(args.farm, db, names["grid"])
        full = {t["key"]: float(t["score"]) for t in grid}
        full_budget = max(int(t["budget"]) for t in grid)
        for kind in ("halving", "hyperband"):
            trials = search_report(args.farm, db, names[kind])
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
            plateaus = None
            if family == "synthetic":
                plateaus = (synthetic_plateau(winner), max(synthetic_plateau(t) for t in trials))
            rows.append(
                (seed, kind, len(trials), spent, grid_cost, won, best, rank, scores, plateaus)
            )

    known = family == "synthetic"
    extra = " winner's plateau | best plateau of the trials |" if known else ""
    print(
        "| search seed | method | trials | episodes given | of the full grid | winner's last-100 return | best of the same trials | winner's rank | gap to the best, % of the trials' range |"
        + extra
    )
    print("|---|---|---|---|---|---|---|---|---|" + ("---|---|" if known else ""))
    for seed, kind, n, spent, grid_cost, won, best, rank, scores, plateaus in rows:
        spread = best - scores[-1]
        gap = 100.0 * (best - won) / spread if spread > 0 else 0.0
        tail = f" {plateaus[0]:.1f} | {plateaus[1]:.1f} |" if plateaus else ""
        print(
            f"| {seed} | {kind} | {n} | {spent} | {100.0 * spent / grid_cost:.1f} % | {won:.1f} | {best:.1f} | {rank} of {n} | {gap:.1f} |"
            + tail
        )


if __name__ == "__main__":
    main()
