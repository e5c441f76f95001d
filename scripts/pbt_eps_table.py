#!/usr/bin/env python3
"""PBT over epsilon against APPO's bandit and PPO, seed by seed (issue 36's fourth contender).

Reads the finished PBT sweeps pbt_eps_sSEED of results/pbt_eps.sqlite
(experiments/pbt_eps/) and, for the same seeds, APPO and PPO at their defaults from
results/paper.sqlite's paper_comparison_ten_seeds (the same task, budget and PPO
settings). Prints a Markdown table per seed, then the means with 95 % t intervals over
the seeds, and the paired differences. PBT's "best member" is the member its own
ranking puts first at the end, its "median member" the median of its 8 members'
last-100 returns; a population is 8 runs' compute against one run for APPO or PPO.

The equal-compute control is read from results/pbt_eps_straight.sqlite when it holds
the seed's pbt_eps_straight_sSEED sweep (experiments/pbt_eps/): the same 8 first members
run straight with their ε fixed, 8 runs' compute too. Its "best" is the run with the
highest last-100 return (the same selection as PBT's best member), its "median" the
median of the 8; the PBT rows are paired with them seed by seed.

PBT's schedule on fresh seeds is read from results/pbt_eps_replay.sqlite when it holds
pbt_eps_replay_sSEED (scripts/pbt_eps_replay_manifests.py): seed SEED's winner's ε
schedule run once on training seed SEED + 10, one run's compute, paired with APPO and
PPO on that seed from results/paper_twenty_seeds.sqlite.

    scripts/pbt_eps_table.py [--pbt results/pbt_eps.sqlite] [--paper results/paper.sqlite]
                             [--straight results/pbt_eps_straight.sqlite]
                             [--replay results/pbt_eps_replay.sqlite]
                             [--twenty results/paper_twenty_seeds.sqlite]
"""

import argparse
import json
import math
import os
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


def straight_runs(conn, seed):
    """(best, median) last-100 return of pbt_eps_straight_sSEED's 8 runs, if all are done."""
    if conn is None:
        return None
    runs = conn.execute(
        "SELECT s.last100_mean FROM sweep_jobs w JOIN jobs j ON j.key = w.key "
        "JOIN summaries s ON s.job = j.key WHERE w.sweep = ? AND j.status = 'done'",
        (f"pbt_eps_straight_s{seed}",),
    ).fetchall()
    if len(runs) != 8:
        return None
    returns = [r for (r,) in runs]
    return (max(returns), statistics.median(returns))


def summaries(path, sweep_like):
    """(algorithm, seed) -> (last-100 return, success) of the done jobs of the sweeps named like `sweep_like`."""
    if not os.path.exists(path):
        return {}
    conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    out = {}
    for sweep, config, mean, success in conn.execute(
        "SELECT w.sweep, j.config, s.last100_mean, s.success_rate FROM jobs j "
        "JOIN sweep_jobs w ON w.key = j.key JOIN summaries s ON s.job = j.key "
        "WHERE w.sweep LIKE ? AND j.status = 'done'", (sweep_like,)
    ):
        config = json.loads(config)
        out[(sweep, config["algorithm"], config["seed"])] = (mean, success)
    return out


def replay_table(args):
    """PBT's winner's schedule of seed s, run once on seed s + 10, against APPO and PPO there."""
    replays = summaries(args.replay, "pbt_eps_replay_s%")
    twenty = summaries(args.twenty, "paper_comparison_twenty_seeds")
    rows = []
    for seed in range(10):
        run = replays.get((f"pbt_eps_replay_s{seed}", "ppo", seed + 10))
        appo = twenty.get(("paper_comparison_twenty_seeds", "appo", seed + 10))
        ppo = twenty.get(("paper_comparison_twenty_seeds", "ppo", seed + 10))
        if run and appo and ppo:
            rows.append((seed, run, appo, ppo))
    if not rows:
        print("\nNo replayed schedule (pbt_eps_replay) yet.")
        return
    print(f"\nPBT's schedule on fresh seeds: each seed's winner's ε schedule run once on seed + 10 "
          f"({len(rows)} seeds), one run's compute, last-100 return and success:\n")
    print("| schedule of PBT seed | run on seed | replay: return | success | APPO: return | success | PPO: return | success |")
    print("|---|---|---|---|---|---|---|---|")
    for seed, run, appo, ppo in rows:
        print(f"| {seed} | {seed + 10} | {run[0]:.1f} | {run[1]:.2f} | {appo[0]:.1f} | {appo[1]:.2f} "
              f"| {ppo[0]:.1f} | {ppo[1]:.2f} |")
    replay = [r[1][0] for r in rows]
    print("\n| contender | mean [95 % t] | replay minus it, paired | replay ahead |")
    print("|---|---|---|---|")
    print(f"| PBT's schedule, replayed | {interval(replay)} | | |")
    for name, i in (("APPO", 2), ("PPO", 3)):
        theirs = [r[i][0] for r in rows]
        wins = sum(1 for o, t in zip(replay, theirs) if o > t)
        print(f"| {name} | {interval(theirs)} | {interval([o - t for o, t in zip(replay, theirs)])} "
              f"| {wins} of {len(rows)} |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pbt", default="results/pbt_eps.sqlite")
    parser.add_argument("--paper", default="results/paper.sqlite")
    parser.add_argument("--straight", default="results/pbt_eps_straight.sqlite")
    parser.add_argument("--replay", default="results/pbt_eps_replay.sqlite")
    parser.add_argument("--twenty", default="results/paper_twenty_seeds.sqlite")
    args = parser.parse_args()
    straight = None
    if os.path.exists(args.straight):
        straight = sqlite3.connect(f"file:{args.straight}?mode=ro", uri=True)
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
            "straight": straight_runs(straight, seed),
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

    replay_table(args)

    paired = [r for r in rows if r["straight"] is not None]
    if not paired:
        print("\nNo finished equal-compute control (pbt_eps_straight) yet.")
        return
    print(f"\nAt equal compute, over the {len(paired)} seeds whose 8 straight runs are done "
          f"(seeds {', '.join(str(r['seed']) for r in paired)}), last-100 return, mean [95 % t]:\n")
    print("| seed | PBT best member | best of the 8 run straight | PBT median member | median of the 8 run straight |")
    print("|---|---|---|---|---|")
    for r in paired:
        print(f"| {r['seed']} | {r['best'][0]:.1f} | {r['straight'][0]:.1f} | {r['median']:.1f} | {r['straight'][1]:.1f} |")
    best = [r["best"][0] for r in paired]
    median = [r["median"] for r in paired]
    straight_best = [r["straight"][0] for r in paired]
    straight_median = [r["straight"][1] for r in paired]
    print("\n| comparison | PBT | the 8 run straight | PBT minus straight, paired | PBT ahead |")
    print("|---|---|---|---|---|")
    for name, ours, theirs in (("best member", best, straight_best),
                               ("median member", median, straight_median)):
        wins = sum(1 for o, t in zip(ours, theirs) if o > t)
        print(f"| {name} | {interval(ours)} | {interval(theirs)} "
              f"| {interval([o - t for o, t in zip(ours, theirs)])} | {wins} of {len(ours)} |")


if __name__ == "__main__":
    main()
