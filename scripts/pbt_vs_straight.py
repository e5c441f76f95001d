#!/usr/bin/env python3
"""PBT against its own first members run straight, on Pendulum.

For each search seed, runs experiments/search_pendulum/search_pendulum_{pbt,straight}_sSEED.json
into one store (the straight runs continue PBT's first segments where they stopped),
then reads the store (SQLite, `pbt_lineage` and `episodes`) and prints a Markdown table:
the last-100 mean return at the full budget of PBT's best member and median member,
against the best and median of the same first members run with their values fixed.

    scripts/pbt_vs_straight.py [--farm target/release/farm] [--db results/search_pbt_pendulum.sqlite]
                               [--seeds 0 1 2 3 4] [--jobs N]
"""

import argparse
import sqlite3
import statistics
import subprocess

FULL = 270
LAST = 100


def farm_run(farm, manifest, db, jobs):
    command = [farm, "run", manifest, "--db", db, "--quiet"]
    if jobs:
        command += ["--jobs", str(jobs)]
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)


def last100(conn, key):
    returns = [
        r
        for (r,) in conn.execute(
            "SELECT episode_return FROM episodes WHERE job = ? AND episode < ? ORDER BY episode",
            (key, FULL),
        )
    ]
    window = returns[-LAST:]
    return sum(window) / len(window)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--farm", default="target/release/farm")
    parser.add_argument("--db", default="results/search_pbt_pendulum.sqlite")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    parser.add_argument("--jobs", type=int, default=None)
    args = parser.parse_args()

    rows = []
    for seed in args.seeds:
        pbt, straight = f"search_pendulum_pbt_s{seed}", f"search_pendulum_straight_s{seed}"
        for name in (pbt, straight):
            farm_run(args.farm, f"experiments/search_pendulum/{name}.json", args.db, args.jobs)
        conn = sqlite3.connect(args.db)
        last = conn.execute(
            "SELECT MAX(generation) FROM pbt_lineage WHERE sweep = ?", (pbt,)
        ).fetchone()[0]
        members = [
            last100(conn, key)
            for (key,) in conn.execute(
                "SELECT key FROM pbt_lineage WHERE sweep = ? AND generation = ? ORDER BY member",
                (pbt, last),
            )
        ]
        first = [
            last100(conn, key)
            for (key,) in conn.execute(
                "SELECT key FROM pbt_lineage WHERE sweep = ? AND generation = 0 ORDER BY member",
                (pbt,),
            )
        ]
        copies = conn.execute(
            "SELECT COUNT(*) FROM pbt_lineage WHERE sweep = ? AND parent_key IS NOT NULL", (pbt,)
        ).fetchone()[0]
        conn.close()
        rows.append((seed, max(members), statistics.median(members), max(first),
                     statistics.median(first), copies))

    print("| search seed | PBT best member | PBT median member | best of the same first members, straight | their median | copies |")
    print("|---|---|---|---|---|---|")
    for seed, best, median, straight_best, straight_median, copies in rows:
        print(f"| {seed} | {best:.1f} | {median:.1f} | {straight_best:.1f} | {straight_median:.1f} | {copies} |")
    wins = sum(1 for r in rows if r[1] > r[3])
    print(f"\nPBT's best member beat the best straight run in {wins} of {len(rows)} search seeds; "
          f"its median member beat the straight median in "
          f"{sum(1 for r in rows if r[2] > r[4])} of {len(rows)}.")


if __name__ == "__main__":
    main()
