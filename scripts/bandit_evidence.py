#!/usr/bin/env python3
"""Do APPO's arms differ at all? A permutation test on the rewards the bandit was paid.

    scripts/bandit_evidence.py DB SWEEP [VARIANT] [--permutations N]

Reads the bandit pulls of the sweep's finished runs of VARIANT (default: the base group,
variant NULL) and tests whether the mean reward differs between arms: the statistic is
the between-arm sum of squares of the pooled rewards (one-way ANOVA's numerator), and its
null distribution comes from shuffling the arm labels within each run, so differences
between runs (their phase, their seed) are kept. Meaningful for the random-clip control,
whose arms are assigned at random; for a bandit, which arm is pulled depends on past
rewards, so read it only as a description.

It also prints the smallest difference between two arms' mean rewards that a two-sided
test at 5 % would detect with 80 % power given the pooled per-pull noise, for the number
of pulls an arm got, and for the pulls a single run gives an arm (what a bandit inside
one run has to work with).
"""

import math
import random
import sqlite3
import sys


def pulls(db, sweep, variant):
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    query = """
        SELECT p.job, p.clip, p.reward FROM bandit_pulls p
        JOIN sweep_jobs s ON s.key = p.job
        JOIN jobs j ON j.key = p.job
        WHERE s.sweep = ? AND j.status = 'done' AND {}
        ORDER BY p.job, p.update_index"""
    if variant is None:
        rows = con.execute(query.format("s.variant IS NULL"), (sweep,)).fetchall()
    else:
        rows = con.execute(query.format("s.variant = ?"), (sweep, variant)).fetchall()
    runs = {}
    for job, clip, reward in rows:
        runs.setdefault(job, []).append((clip, reward))
    return list(runs.values())


def between_ss(runs):
    groups = {}
    for run in runs:
        for clip, reward in run:
            groups.setdefault(clip, []).append(reward)
    rewards = [r for run in runs for _, r in run]
    grand = sum(rewards) / len(rewards)
    return sum(len(g) * (sum(g) / len(g) - grand) ** 2 for g in groups.values()), groups


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    permutations = 5000
    if "--permutations" in sys.argv:
        permutations = int(sys.argv[sys.argv.index("--permutations") + 1])
        args.remove(str(permutations))
    if len(args) not in (2, 3):
        sys.exit(__doc__)
    db, sweep = args[0], args[1]
    variant = args[2] if len(args) == 3 else None
    runs = pulls(db, sweep, variant)
    if not runs:
        sys.exit(f"no finished runs with bandit pulls in sweep {sweep} variant {variant}")
    observed, groups = between_ss(runs)
    # Pooled within-arm-and-run noise: residuals around each run's per-arm mean.
    residual, dof = 0.0, 0
    for run in runs:
        by_arm = {}
        for clip, reward in run:
            by_arm.setdefault(clip, []).append(reward)
        for g in by_arm.values():
            m = sum(g) / len(g)
            residual += sum((r - m) ** 2 for r in g)
            dof += len(g) - 1
    sigma = math.sqrt(residual / dof)
    rng = random.Random(0)
    exceed = 0
    for _ in range(permutations):
        shuffled = []
        for run in runs:
            clips = [c for c, _ in run]
            rng.shuffle(clips)
            shuffled.append([(c, r) for c, (_, r) in zip(clips, run)])
        if between_ss(shuffled)[0] >= observed:
            exceed += 1
    p = (exceed + 1) / (permutations + 1)
    total = sum(len(run) for run in runs)
    print(f"sweep {sweep}, variant {variant or '(base)'}: {len(runs)} runs, {total} pulls, "
          f"{len(groups)} arms")
    print(f"per-pull noise (pooled within arm and run): sigma = {sigma:.0f}")
    for clip in sorted(groups):
        g = groups[clip]
        m = sum(g) / len(g)
        print(f"  arm {clip:<6} pulls {len(g):4d}  mean reward {m:8.1f}  (se {sigma / math.sqrt(len(g)):.0f})")
    print(f"arms differ? permutation test within runs ({permutations} shuffles): p = {p:.3f}")
    per_arm = total / len(groups)
    per_run_arm = per_arm / len(runs)
    z = 1.96 + 0.84
    print(f"smallest detectable difference of two arm means (5 %, power 80 %): "
          f"{z * sigma * math.sqrt(2 / per_arm):.0f} with {per_arm:.0f} pulls an arm (all runs), "
          f"{z * sigma * math.sqrt(2 / per_run_arm):.0f} with {per_run_arm:.0f} (one run)")


if __name__ == "__main__":
    main()
