#!/usr/bin/env python3
"""Mean training return in an episode window, per group of a sweep, over seeds.

    scripts/window_means.py DB SWEEP FIRST LAST

For every group (variant, algorithm, grid axes but seed) of SWEEP's finished jobs: each
run's mean return over episodes FIRST..LAST (inclusive, 0-based), then the mean over runs
with a 95 % percentile-bootstrap interval (2000 resamples, seed 0) and the runs' values.
Used for claims about a point of the curve ("1400 after 500 episodes"), which the
last-100 statistics of `farm report --stats` do not cover.
"""

import json
import random
import sqlite3
import sys


def main():
    if len(sys.argv) != 5:
        sys.exit(__doc__)
    db, sweep, first, last = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    rows = con.execute(
        """SELECT s.key, s.variant, s.axes, j.algorithm, j.seed, AVG(e.episode_return)
           FROM sweep_jobs s JOIN jobs j ON j.key = s.key
           JOIN episodes e ON e.job = s.key
           WHERE s.sweep = ? AND j.status = 'done' AND e.episode BETWEEN ? AND ?
           GROUP BY s.key ORDER BY s.position""",
        (sweep, first, last),
    ).fetchall()
    groups = {}
    for _key, variant, axes, algorithm, seed, mean in rows:
        axes = {k: v for k, v in json.loads(axes).items() if k != "seed"}
        label = " · ".join([variant or "-", algorithm] + [f"{k}={v}" for k, v in sorted(axes.items())])
        groups.setdefault(label, []).append((seed, mean))
    rng = random.Random(0)
    print(f"Mean return over episodes {first}-{last}, per run, then over runs (95 % bootstrap):\n")
    print("| group | runs | mean | low | high | per seed |")
    print("|---|---|---|---|---|---|")
    for label, runs in groups.items():
        values = [m for _, m in runs]
        means = sorted(
            sum(rng.choice(values) for _ in values) / len(values) for _ in range(2000)
        )
        mean = sum(values) / len(values)
        per_seed = ", ".join(f"{m:.0f}" for _, m in sorted(runs))
        print(f"| {label} | {len(values)} | {mean:.0f} | {means[49]:.0f} | {means[1949]:.0f} | {per_seed} |")


if __name__ == "__main__":
    main()
