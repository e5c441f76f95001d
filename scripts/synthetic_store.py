#!/usr/bin/env python3
"""Fills a store whose jobs `farm run` registered and ran (too small to train) with
synthetic results to the schema of docs/STORE.md, for measuring `report`, `plot` and the
HTML page at scale (scripts/scale.sh).

    scripts/synthetic_store.py DB SWEEP EPISODES [PULLS]

Every job of SWEEP gets EPISODES episodes (returns around a job-specific level, goals with
a job-specific probability, 150-step episodes), a summary computed from them as the farm
computes it (last 100 episodes, best 100-episode window), and its `jobs` row's counts;
with PULLS, also that many bandit pulls over the nine arms of `arms9`, drifting from
uniform towards one arm per job. Its other result rows are left as the run wrote them.
Deterministic (seeded by the job's position).
"""

import json
import random
import sqlite3
import statistics
import sys


def main():
    db, sweep, episodes = sys.argv[1], sys.argv[2], int(sys.argv[3])
    pulls = int(sys.argv[4]) if len(sys.argv) > 4 else 0
    clips = [0.04, 0.06, 0.08, 0.1, 0.12, 0.14, 0.16, 0.18, 0.2]
    store = sqlite3.connect(db)
    store.execute("PRAGMA journal_mode = WAL")
    store.execute("PRAGMA synchronous = OFF")
    keys = [k for (k,) in store.execute(
        "SELECT key FROM sweep_jobs WHERE sweep = ? ORDER BY position", (sweep,))]
    with store:
        for position, key in enumerate(keys):
            rng = random.Random(position)
            level, p_goal = rng.uniform(-500, 2000), rng.uniform(0.3, 0.95)
            rows, steps = [], 0
            for episode in range(episodes):
                goal = rng.random() < p_goal
                length = 150
                steps += length
                ret = level + rng.gauss(0, 300) + (1000 if goal else -1000)
                outcome = "goal" if goal else "collision"
                rows.append((key, episode, steps, ret, length, outcome, ret, 0.0, 0.0,
                             int(goal)))
            store.execute("DELETE FROM episodes WHERE job = ?", (key,))
            store.executemany("INSERT INTO episodes VALUES (?,?,?,?,?,?,?,?,?,?)", rows)
            if pulls:
                favourite = rng.randrange(len(clips))
                values = [None] * len(clips)
                counts = [0] * len(clips)
                pull_rows = []
                for update in range(pulls):
                    arm = favourite if rng.random() < update / pulls else rng.randrange(len(clips))
                    reward = rng.gauss(0, 500)
                    counts[arm] += 1
                    values[arm] = reward if values[arm] is None else 0.9 * values[arm] + 0.1 * reward
                    pull_rows.append((key, update, arm, clips[arm], reward,
                                      json.dumps(values), json.dumps(counts)))
                store.execute("DELETE FROM bandit_pulls WHERE job = ?", (key,))
                store.executemany("INSERT INTO bandit_pulls VALUES (?,?,?,?,?,?,?)", pull_rows)
            tail = rows[-100:]
            goals = [r[5] == "goal" for r in rows]
            window = min(100, len(goals))
            running = best = sum(goals[:window])
            for i in range(window, len(goals)):
                running += goals[i] - goals[i - window]
                best = max(best, running)
            best /= window
            returns = [r[3] for r in tail]
            store.execute(
                "UPDATE summaries SET last100_mean = ?, last100_var = ?, success_rate = ?, "
                "collision_rate = ?, episodes = ?, env_steps = ?, best100_success = ? "
                "WHERE job = ?",
                (statistics.fmean(returns), statistics.pvariance(returns),
                 sum(r[5] == "goal" for r in tail) / len(tail),
                 sum(r[5] == "collision" for r in tail) / len(tail), episodes, steps, best, key))
            store.execute("UPDATE jobs SET episodes = ?, env_steps = ? WHERE key = ?",
                          (episodes, steps, key))
    store.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    store.close()


if __name__ == "__main__":
    main()
