#!/usr/bin/env python3
"""Same task, two implementations: Stable-Baselines3's PPO and SAC against the farm's.

Not part of CI (it needs torch and takes hours). Each SB3 run trains on
farm/AUVNavigation-v0, easy, for a number of *episodes* (the farm's budget unit) and
writes one JSON line per episode to OUT/sb3_ALGO_seedS.jsonl; `report` puts them beside
the farm's runs of the same seeds from a farm store, in the table of docs/LEARNERS.md
("Same task, two implementations").

    pip install ./python stable-baselines3
    scripts/crosscheck_sb3.py run --algo ppo --seed 0      # one run; a finished one is skipped
    scripts/crosscheck_sb3.py report --db results/learning.sqlite
    scripts/crosscheck_sb3.py run --algo ppo --seed 0 --reading paper_faithful --n-steps 512
    scripts/crosscheck_sb3.py report-reading --reading paper_faithful   # issue 35's table

The SB3 run of seed s sees the farm job of seed s's episodes: the same site (layout
seed s) and the same sequence of starts and targets (reset stream of training env 0).
Hyperparameters are the farm's AUV defaults (docs/LEARNERS.md) as far as SB3 has them;
where it has not, the difference is listed in `DIFFERENCES` and printed with the report.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sqlite3
import sys
import time

import gymnasium
import numpy as np

import farm_env

DIFFERENCES = {
    "ppo": [
        "target_kl: SB3 stops an update's epochs mid-epoch once approx. KL > 1.5 x 0.02; "
        "the farm finishes the epoch and stops when KL > 0.02",
        "reward scaling: SB3's VecNormalize divides by the std of the discounted return, "
        "like the farm, but updates its statistics from every env step it sees",
    ],
    "sac": [
        "one learning rate (3e-4) for actor, critics and alpha; the farm uses 3e-4 for the "
        "actor and alpha, 1e-3 for the critics (CleanRL)",
        "actor updated every step; the farm (CleanRL) updates it twice every second step",
    ],
}


class HideEpisodeFlags(gymnasium.ObservationWrapper):
    """Zeroes the done flag chi, which the farm's learners never see either."""

    def __init__(self, env):
        super().__init__(env)
        self.flags = list(env.unwrapped.spec_farm["episode_flags"])

    def observation(self, observation):
        observation = observation.copy()
        observation[self.flags] = 0.0
        return observation


class EpisodeLog(gymnasium.Wrapper):
    """Records each finished episode's raw return, length and outcome."""

    def __init__(self, env, episodes):
        super().__init__(env)
        self.episodes = episodes
        self.ret, self.length, self.env_steps = 0.0, 0, 0

    def reset(self, **kwargs):
        self.ret, self.length = 0.0, 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.ret += reward
        self.length += 1
        self.env_steps += 1
        if terminated or truncated:
            self.episodes.append({
                "episode": len(self.episodes), "env_steps": self.env_steps,
                "return": self.ret, "length": self.length, "outcome": info["outcome"],
                "targets_reached": info["targets_reached"],
            })
        return obs, reward, terminated, truncated, info


# The env of each reading, as the farm's manifests give it (`farm env --config`'s JSON).
READINGS = {
    # docs/LEARNERS.md's defaults: one target, 2048-step rollouts, target_kl 0.02.
    "first": {"env": None, "target_kl": 0.02, "n_steps": 2048,
              "db": "results/learning.sqlite", "sweep": "learnability", "variant": None},
    # experiments/paper_faithful_comparison.json: two targets, an update per episode (SB3
    # rollouts are fixed length: --n-steps says how long), no target_kl.
    "paper_faithful": {
        "env": {"world": {"targets": 2, "medium_obstacles": {"count": 12},
                          "hard_obstacles": {"count": 16}}},
        "target_kl": None, "n_steps": 2000,
        "db": "results/paper_faithful.sqlite", "sweep": "paper_faithful_comparison",
        "variant": "ppo",
    },
}


def run_name(algo, reading, n_steps):
    """The file stem of one SB3 run's episodes (the first reading keeps its old names)."""
    if reading == "first":
        return f"sb3_{algo}"
    if algo == "sac":
        return f"sb3_sac_{reading}"
    return f"sb3_{algo}_{reading}_n{n_steps}"


def make_env(episodes, reading="first"):
    env = farm_env.AuvEnv(difficulty="easy", config=READINGS[reading]["env"])
    env = HideEpisodeFlags(env)
    env = EpisodeLog(env, episodes)
    # The farm's learners act in [-1, 1] and command bias + scale * u.
    return gymnasium.wrappers.RescaleAction(env, -1.0, 1.0)


def run(args):
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    torch.set_num_threads(args.threads)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    reading = READINGS[args.reading]
    n_steps = args.n_steps or reading["n_steps"]
    path = out / f"{run_name(args.algo, args.reading, n_steps)}_seed{args.seed}.jsonl"
    if path.exists() and sum(1 for _ in path.open()) >= args.episodes:
        print(f"{path}: already has {args.episodes} episodes", file=sys.stderr)
        return
    episodes: list[dict] = []
    venv = DummyVecEnv([lambda: make_env(episodes, args.reading)])
    venv.seed(args.seed)
    venv.set_options({"training_env": 0})

    class StopAfterEpisodes(BaseCallback):
        def _on_step(self) -> bool:
            return len(episodes) < args.episodes

    if args.algo == "ppo":
        venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0,
                            clip_reward=10.0, gamma=0.99)
        model = PPO(
            "MlpPolicy", venv, learning_rate=3e-4, n_steps=n_steps, batch_size=64, n_epochs=10,
            gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, vf_coef=0.5,
            max_grad_norm=0.5, target_kl=reading["target_kl"], seed=args.seed, device="cpu",
            policy_kwargs=dict(net_arch=dict(pi=[256, 256], vf=[256, 256]),
                               activation_fn=torch.nn.Tanh, log_std_init=0.0,
                               ortho_init=True),
        )
    else:
        model = SAC(
            "MlpPolicy", venv, learning_rate=3e-4, buffer_size=1_000_000,
            learning_starts=5000, batch_size=256, tau=0.005, gamma=0.99, train_freq=1,
            gradient_steps=1, ent_coef="auto_1.0", target_update_interval=1, seed=args.seed,
            device="cpu", policy_kwargs=dict(net_arch=[256, 256]),
        )
    start = time.time()
    # Far more steps than 1000 episodes can take; the callback stops at the episode count.
    model.learn(total_timesteps=args.episodes * 2000, callback=StopAfterEpisodes())
    wall = time.time() - start
    with path.open("w") as file:
        for record in episodes[: args.episodes]:
            file.write(json.dumps(record) + "\n")
    print(f"{path}: {len(episodes)} episodes, {episodes[-1]['env_steps']} steps, "
          f"{wall:.0f} s", file=sys.stderr)


def last100(episodes):
    tail = episodes[-100:]
    return (float(np.mean([e["return"] for e in tail])),
            float(np.mean([e["outcome"] == "goal" for e in tail])))


def farm_runs(db, algo, seeds, sweep):
    """Per-episode records of the farm's default runs of `algo` on easy, by seed."""
    store = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    rows = store.execute(
        "SELECT j.seed, j.key FROM jobs j JOIN sweep_jobs s ON s.key = j.key "
        "WHERE s.sweep = ? AND j.algorithm = ? AND j.difficulty = 'easy' "
        "AND j.status = 'done'", (sweep, algo)).fetchall()
    runs = {}
    for seed, key in rows:
        if seed in seeds and seed not in runs:
            runs[seed] = [
                {"return": r, "outcome": o, "env_steps": n} for r, o, n in store.execute(
                    "SELECT episode_return, outcome, env_steps FROM episodes WHERE job = ? "
                    "ORDER BY episode", (key,))
            ]
    return runs


def report(args):
    out = pathlib.Path(args.out)
    seeds = list(args.seeds)
    rows = []
    curves = {}
    for algo in ("ppo", "sac"):
        farm = farm_runs(args.db, algo, seeds, args.sweep)
        for seed in seeds:
            path = out / f"sb3_{algo}_seed{seed}.jsonl"
            sb3 = [json.loads(line) for line in path.open()] if path.exists() else None
            for name, episodes in (("farm", farm.get(seed)), ("SB3", sb3)):
                if not episodes:
                    rows.append((algo, name, seed, None, None, None, None))
                    continue
                ret, success = last100(episodes)
                rows.append((algo, name, seed, ret, success, len(episodes),
                             episodes[-1]["env_steps"]))
                curves[(algo, name, seed)] = [e["return"] for e in episodes]
    print("| learner | implementation | seed | last-100 return | last-100 success | "
          "episodes | env steps |")
    print("|---|---|---|---|---|---|---|")
    for algo, name, seed, ret, success, n, steps in rows:
        if ret is None:
            print(f"| {algo.upper()} | {name} | {seed} | – | – | not run | – |")
        else:
            print(f"| {algo.upper()} | {name} | {seed} | {ret:.0f} | {success:.0%} | {n} | "
                  f"{steps} |")
    print()
    for algo in ("ppo", "sac"):
        for name in ("farm", "SB3"):
            got = [r for r in rows if r[0] == algo and r[1] == name and r[3] is not None]
            if got:
                returns = [r[3] for r in got]
                success = [r[4] for r in got]
                print(f"{algo.upper()} {name}: {len(got)} seeds, return "
                      f"{np.mean(returns):.0f} (seeds {', '.join(f'{x:.0f}' for x in returns)}),"
                      f" success {np.mean(success):.0%} "
                      f"(seeds {', '.join(f'{x:.0%}' for x in success)})")
    print()
    for algo, differences in DIFFERENCES.items():
        for difference in differences:
            print(f"* {algo.upper()}: {difference}")
    if args.figure:
        plot(curves, args.figure)


# Two-sided 95 % Student t quantiles by degrees of freedom, for the seeds' mean.
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306,
        9: 2.262, 10: 2.228, 14: 2.145, 19: 2.093}


def mean_interval(values):
    """Mean with a 95 % t interval over the seeds (None where fewer than two)."""
    n = len(values)
    mean = float(np.mean(values))
    if n < 2:
        return mean, None
    t = T975.get(n - 1, 1.96)
    half = t * float(np.std(values, ddof=1)) / np.sqrt(n)
    return mean, (mean - half, mean + half)


def report_reading(args):
    """The farm's PPO beside SB3's under one reading, per seed and over the seeds."""
    reading = READINGS[args.reading]
    out = pathlib.Path(args.out)
    seeds = list(args.seeds)
    store = sqlite3.connect(f"file:{args.db or reading['db']}?mode=ro", uri=True)
    farm = {}
    for seed, key in store.execute(
            "SELECT j.seed, j.key FROM jobs j JOIN sweep_jobs s ON s.key = j.key "
            "WHERE s.sweep = ? AND j.algorithm = 'ppo' AND j.status = 'done' "
            "AND j.difficulty = 'easy'", (args.sweep or reading["sweep"],)):
        if seed in seeds:
            farm[seed] = [{"return": r, "outcome": o, "env_steps": n} for r, o, n in store.execute(
                "SELECT episode_return, outcome, env_steps FROM episodes WHERE job = ? "
                "ORDER BY episode", (key,))]
    implementations = [("farm (an update per episode)", farm)]
    for n_steps in args.n_steps:
        runs = {}
        for seed in seeds:
            path = out / f"{run_name('ppo', args.reading, n_steps)}_seed{seed}.jsonl"
            if path.exists():
                runs[seed] = [json.loads(line) for line in path.open()]
        implementations.append((f"SB3, n_steps {n_steps}", runs))
    print("| PPO | seed | last-100 return | last-100 success | env steps |")
    print("|---|---|---|---|---|")
    for name, runs in implementations:
        for seed in seeds:
            if seed not in runs:
                print(f"| {name} | {seed} | – | – | not run |")
                continue
            ret, success = last100(runs[seed])
            print(f"| {name} | {seed} | {ret:.0f} | {success:.0%} | {runs[seed][-1]['env_steps']} |")
    print()
    print("| PPO | seeds | last-100 return, mean [95 % t] | last-100 success, mean [95 % t] |")
    print("|---|---|---|---|")
    for name, runs in implementations:
        got = [last100(runs[s]) for s in seeds if s in runs]
        if not got:
            print(f"| {name} | 0 | – | – |")
            continue
        cells = []
        for values, fmt in (([g[0] for g in got], "{:.0f}"), ([g[1] for g in got], "{:.2f}")):
            mean, interval = mean_interval(values)
            cells.append(fmt.format(mean) + ("" if interval is None else
                         " [" + fmt.format(interval[0]) + ", " + fmt.format(interval[1]) + "]"))
        print(f"| {name} | {len(got)} | {cells[0]} | {cells[1]} |")


def plot(curves, figure):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, algo in zip(axes, ("ppo", "sac")):
        for (a, name, seed), returns in sorted(curves.items()):
            if a != algo:
                continue
            window = 20
            smooth = np.convolve(returns, np.ones(window) / window, mode="valid")
            ax.plot(np.arange(window, len(returns) + 1), smooth,
                    color="#1d3557" if name == "farm" else "#e76f51", alpha=0.8,
                    label=f"{name}" if seed == min(s for (b, n, s) in curves if b == a and n == name) else None)
        ax.set_title(f"{algo.upper()} on easy, one line per seed")
        ax.set_xlabel("episode")
        ax.legend()
    axes[0].set_ylabel("episode return (20-episode moving average)")
    fig.tight_layout()
    fig.savefig(figure, dpi=120)
    print(f"wrote {figure}", file=sys.stderr)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="train one SB3 run")
    r.add_argument("--algo", choices=["ppo", "sac"], required=True)
    r.add_argument("--seed", type=int, required=True)
    r.add_argument("--episodes", type=int, default=1000)
    r.add_argument("--threads", type=int, default=1, help="torch threads")
    r.add_argument("--out", default="results/crosscheck")
    r.add_argument("--reading", choices=sorted(READINGS), default="first",
                   help="the task and PPO settings of a reading (the farm's manifests)")
    r.add_argument("--n-steps", type=int,
                   help="PPO's rollout length (default: the reading's, 2048 or 2000)")
    p = sub.add_parser("report", help="the table of docs/LEARNERS.md")
    p.add_argument("--db", default="results/learning.sqlite")
    p.add_argument("--sweep", default="learnability")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--out", default="results/crosscheck")
    p.add_argument("--figure", help="also draw the curves into this PNG (needs matplotlib)")
    q = sub.add_parser("report-reading",
                       help="the farm's PPO beside SB3's under a reading (issue 35's table)")
    q.add_argument("--reading", choices=sorted(READINGS), default="paper_faithful")
    q.add_argument("--n-steps", type=int, nargs="+", default=[2000, 512])
    q.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    q.add_argument("--db", help="default: the reading's store")
    q.add_argument("--sweep", help="default: the reading's sweep")
    q.add_argument("--out", default="results/crosscheck")
    args = parser.parse_args()
    {"run": run, "report": report, "report-reading": report_reading}[args.command](args)


if __name__ == "__main__":
    main()
