#!/usr/bin/env python3
"""Per run of a sweep: last-100 success rate against the run's best 100-episode window.

The learners issue's "no collapse" goal: for every run, last-100 success >= best window
- 10 points. Reads the store read-only (docs/STORE.md); prints a Markdown table.

    scripts/collapse_check.py results/learning.sqlite learnability
"""
import sys

from sweep_runs import finished_runs


def main() -> int:
    con, jobs = finished_runs(__doc__)
    print("| group | difficulty | seed | best 100-window success | at episodes | last-100 success | collapsed (> 10 points down) |")
    print("|---|---|---|---|---|---|---|")
    collapsed = 0
    for key, group, difficulty, seed in jobs:
        goals = [o == "goal" for (o,) in con.execute(
            "SELECT outcome FROM episodes WHERE job = ? ORDER BY episode", (key,))]
        window = min(100, len(goals))
        running = sum(goals[:window])
        best, best_start = running, 0
        for start in range(1, len(goals) - window + 1):
            running += goals[start + window - 1] - goals[start - 1]
            if running > best:
                best, best_start = running, start
        last = sum(goals[-window:])
        down = 100.0 * (best - last) / window > 10.0
        collapsed += down
        print(f"| {group} | {difficulty} | {seed} | {100.0 * best / window:.0f} % | "
              f"{best_start}–{best_start + window - 1} | {100.0 * last / window:.0f} % | "
              f"{'yes' if down else 'no'} |")
    print(f"\n{collapsed} of {len(jobs)} runs collapsed.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
