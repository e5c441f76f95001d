#!/usr/bin/env python3
"""PBT over epsilon against APPO's bandit and PPO, seed by seed (issue 36's fourth contender).

Reads the finished PBT sweeps pbt_eps_sSEED of results/pbt_eps.sqlite
(experiments/pbt_eps/) and, for the same seeds, APPO and PPO at their defaults from
results/paper.sqlite's paper_comparison_ten_seeds (the same task, budget and PPO
settings). Prints a Markdown table per seed, then the means with 95 % t intervals over
the seeds, and the paired differences. PBT's "best member" is the member its own
ranking puts first at the end, its "median member" the median of its 8 members'
last-100 returns; a population is 8 runs' compute against one run for APPO or PPO.

    scripts/pbt_eps_table.py [--pbt results/pbt_eps.sqlite] [--paper results/paper.sqlite]
"""

import argparse
import json
import math
import sqlite3
import statistics

# Two-sided 95 % Student t quantiles by degrees of freedom.
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262}


def interval(values):
    mean = statistics.fmean(values)
    if len(values) < 2:
        return f"{mean:.1f}"
    half = T975.get(len(values) - 1, 1.96) * statistics.stdev(values) / math.sqrt(len(values))
    return f"{mean:.1f} [{mean - half:.1f}, {mean + half:.1f}]"


def last100(conn, key, full=1000):
    rows = conn.execute(
        "SELECT episode_return, outcome FROM episodes WHERE job = ? AND episode < ? ORDER BY episode",
        (key, full),
    ).fetchall()[-100:]
    return (statistics.fmean(r for r, _ in rows),
            statistics.fmean(1.0 if o == "goal" else 0.0 for _, o in rows))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pbt", default="results/pbt_eps.sqlite")
    parser.add_argument("--paper", default="results/paper.sqlite")
    args = parser.parse_args()
    pbt = sqlite3.connect(f"file:{args.pbt}?mode=ro", uri=True)
    paper = sqlite3.connect(f"file:{args.paper}?mode=ro", uri=True)
    defaults = {}
    for config, mean, success in paper.execute(
        "SELECT j.config, s.last100_mean, s.success_rate FROM jobs j JOIN sweep_jobs w ON w.key = j.key "
        "JOIN summaries s ON s.job = j.key WHERE w.sweep = 'paper_comparison_ten_seeds'"
    ):
        config = json.loads(config)
        defaults[(config["algorithm"], config["seed"])] = (mean, success)

    rows = []
    for seed in range(10):
        sweep = f"pbt_eps_s{seed}"
        last = pbt.execute(
            "SELECT MAX(generation) FROM pbt_lineage WHERE sweep = ?", (sweep,)
        ).fetchone()[0]
        if last != 9:
            continue
        members = pbt.execute(
            "SELECT l.member, l.key, l.score, j.status FROM pbt_lineage l JOIN jobs j ON j.key = l.key "
            "WHERE l.sweep = ? AND l.generation = ? ORDER BY l.member",
            (sweep, last),
        ).fetchall()
        if any(status != "done" for *_, status in members) or any(s is None for _, _, s, _ in members):
            continue
        best = max(members, key=lambda m: (m[2], -m[0]))
        scores = [last100(pbt, key) for _, key, _, _ in members]
        epsilon = json.loads(pbt.execute("SELECT config FROM jobs WHERE key = ?", (best[1],)).fetchone()[0])["ppo"]["clip_coef"]
        rows.append({
            "seed": seed,
            "best": last100(pbt, best[1]),
            "median": statistics.median(s[0] for s in scores),
            "epsilon": epsilon,
            "appo": defaults[("appo", seed)],
            "ppo": defaults[("ppo", seed)],
        })

    print("| seed | PBT best member: return | success | its final ε | PBT median member: return | APPO: return | success | PPO: return | success |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['seed']} | {r['best'][0]:.1f} | {r['best'][1]:.2f} | {r['epsilon']} | {r['median']:.1f} "
              f"| {r['appo'][0]:.1f} | {r['appo'][1]:.2f} | {r['ppo'][0]:.1f} | {r['ppo'][1]:.2f} |")
    if not rows:
        print("\nNo finished PBT sweep yet.")
        return
    print(f"\nOver {len(rows)} seeds, last-100 return, mean [95 % t]:\n")
    print("| contender | mean | PBT best member minus it, paired | PBT median member minus it, paired |")
    print("|---|---|---|---|")
    best = [r["best"][0] for r in rows]
    median = [r["median"] for r in rows]
    print(f"| PBT over ε, best member | {interval(best)} | | |")
    print(f"| PBT over ε, median member | {interval(median)} | | |")
    for name in ("appo", "ppo"):
        theirs = [r[name][0] for r in rows]
        print(f"| {name.upper()} | {interval(theirs)} "
              f"| {interval([b - t for b, t in zip(best, theirs)])} "
              f"| {interval([m - t for m, t in zip(median, theirs)])} |")
    ahead = {name: sum(1 for r in rows if r["median"] > r[name][0]) for name in ("appo", "ppo")}
    print(f"\nThe median member is ahead of APPO on {ahead['appo']} of {len(rows)} seeds "
          f"and of PPO on {ahead['ppo']}.")


if __name__ == "__main__":
    main()
