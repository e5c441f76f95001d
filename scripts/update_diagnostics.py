#!/usr/bin/env python3
"""PPO's updates, window by window of training episodes, under two readings: what the
learner's own diagnostics (the `updates` table) did while its success rose and fell.

    scripts/update_diagnostics.py                     # the table of REPRODUCTION.md (issue 35)

For each reading (a store, a sweep, an algorithm) and each window of 100 training
episodes, over the runs: the success rate, the transitions per update (the rollout: with
an update per episode, the episode's length), and the medians over the window's updates
of approx-KL (the last minibatch's mean((r - 1) - log r)), the clip fraction, the
explained variance and the gradient norm before clipping, with the 90th percentile of
approx-KL beside its median (blow-ups show there first). Standard library only.
"""

from __future__ import annotations

import argparse
import bisect
import sqlite3
import statistics

READINGS = [
    ("first (2048-step rollouts, target_kl 0.02)", "results/paper.sqlite",
     "paper_comparison_ten_seeds", "ppo"),
    ("paper-faithful (an update per episode, no target_kl)", "results/paper_faithful.sqlite",
     "paper_faithful_comparison_ten_seeds", "ppo"),
    ("first, APPO", "results/paper.sqlite", "paper_comparison_ten_seeds", "appo"),
    ("paper-faithful, APPO", "results/paper_faithful.sqlite",
     "paper_faithful_comparison_ten_seeds", "appo"),
]


def quantile(values, q):
    values = sorted(values)
    if not values:
        return float("nan")
    position = q * (len(values) - 1)
    lo = int(position)
    hi = min(lo + 1, len(values) - 1)
    return values[lo] + (values[hi] - values[lo]) * (position - lo)


def runs(db, sweep, algorithm):
    store = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    keys = [k for (k,) in store.execute(
        "SELECT j.key FROM jobs j JOIN sweep_jobs s ON s.key = j.key WHERE s.sweep = ? "
        "AND j.algorithm = ? AND j.status = 'done' AND EXISTS "
        "(SELECT 1 FROM updates u WHERE u.job = j.key) ORDER BY j.seed", (sweep, algorithm))]
    for key in keys:
        episodes = store.execute(
            "SELECT env_steps, outcome FROM episodes WHERE job = ? ORDER BY episode",
            (key,)).fetchall()
        updates = store.execute(
            "SELECT env_steps, approx_kl, clip_fraction, explained_variance, grad_norm, "
            "minibatches, epochs FROM updates WHERE job = ? ORDER BY update_index",
            (key,)).fetchall()
        yield episodes, updates


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--window", type=int, default=100)
    args = parser.parse_args()
    for name, db, sweep, algorithm in READINGS:
        windows = {}
        count = 0
        for episodes, updates in runs(db, sweep, algorithm):
            count += 1
            ends = [steps for steps, _ in episodes]
            previous = 0
            for steps, kl, clip, ev, grad, minibatches, epochs in updates:
                # The update belongs to the window of the episode training had reached.
                episode = min(bisect.bisect_left(ends, steps), len(ends) - 1)
                w = windows.setdefault(episode // args.window, {
                    "kl": [], "clip": [], "ev": [], "grad": [], "rollout": [], "goals": 0,
                    "episodes": 0})
                if kl is not None:
                    w["kl"].append(kl)
                if clip is not None:
                    w["clip"].append(clip)
                if ev is not None:
                    w["ev"].append(ev)
                if grad is not None:
                    w["grad"].append(grad)
                w["rollout"].append(steps - previous)
                previous = steps
            for i, (_, outcome) in enumerate(episodes):
                w = windows.setdefault(i // args.window, {
                    "kl": [], "clip": [], "ev": [], "grad": [], "rollout": [], "goals": 0,
                    "episodes": 0})
                w["goals"] += outcome == "goal"
                w["episodes"] += 1
        print(f"\n**{name}** (`{sweep}`, {count} runs with update records)\n")
        print("| episodes | success | transitions per update (median) | approx-KL median | "
              "approx-KL 90th pct | clip fraction | explained variance | grad norm |")
        print("|---|---|---|---|---|---|---|---|")
        for index in sorted(windows):
            w = windows[index]
            lo = index * args.window
            print(f"| {lo}–{lo + args.window - 1} | {w['goals'] / max(w['episodes'], 1):.2f} | "
                  f"{statistics.median(w['rollout']):.0f} | {quantile(w['kl'], 0.5):.4f} | "
                  f"{quantile(w['kl'], 0.9):.4f} | {quantile(w['clip'], 0.5):.3f} | "
                  f"{quantile(w['ev'], 0.5):.2f} | {quantile(w['grad'], 0.5):.2f} |")


if __name__ == "__main__":
    main()
