#!/usr/bin/env python3
"""The Pendulum-v1 validation as a distribution over seeds (docs/LEARNERS.md).

Runs (or resumes) experiments/pendulum_validation.json with `farm run`, evaluates every
finished job's final policy for 10 deterministic episodes with `farm eval` (the
evaluation tests/learners_pendulum.rs makes), and prints per group the sorted per-seed
evaluation returns, their median and the share of seeds at or above -200.

    scripts/pendulum_validation.py [--db results/pendulum.sqlite] [--farm target/release/farm]
"""
import argparse, json, statistics, subprocess, sys

EPISODES = 100

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--db", default="results/pendulum.sqlite")
parser.add_argument("--farm", default="target/release/farm")
parser.add_argument("--manifest", default="experiments/pendulum_validation.json")
parser.add_argument("--no-run", action="store_true", help="only evaluate what the store has")
args = parser.parse_args()


def farm(*words):
    return subprocess.run([args.farm, *words], check=True, capture_output=True, text=True).stdout


if not args.no_run:
    subprocess.run([args.farm, "run", args.manifest, "--db", args.db, "--quiet"], check=True)
plan = json.loads(farm("plan", args.manifest, "--json", "--db", args.db))
groups = {}
for job in plan["jobs"]:
    if job["status"] != "done":
        continue
    evaluation = json.loads(farm("eval", "--db", args.db, "--job", job["key"], "--episodes", str(EPISODES)))
    name = job["variant"] or job["config"]["algorithm"]
    groups.setdefault(name, []).append((job["axes"]["seed"], evaluation["mean_return"]))

print("| group | seeds | median | mean | lowest | share >= -200 | per seed (0, 1, ...) |")
print("|---|---|---|---|---|---|---|")
for name, results in groups.items():
    results.sort()
    returns = [r for _, r in results]
    share = sum(r >= -200 for r in returns) / len(returns)
    print(
        f"| {name} | {len(returns)} | {statistics.median(returns):.1f} | "
        f"{statistics.mean(returns):.1f} | {min(returns):.1f} | {share:.2f} | "
        + ", ".join(f"{r:.1f}" for r in returns)
        + " |"
    )
