#!/usr/bin/env python3
"""Env steps per second from Python (docs/PERFORMANCE.md, "From Python").

    pip install ./python
    scripts/python_throughput.py [--seconds 3]

Random actions drawn up front; an episode that ends is reset inside the timed loop, as a
learner's collection loop would. Prints a markdown table: the farm's AUV env (one env;
the vector env of 16, counting every sub-env's step), the farm's Pendulum, and
Gymnasium's pure-Python Pendulum-v1 (through gymnasium.make, and unwrapped).
"""

import argparse
import time

import gymnasium
import numpy as np

import farm_env


def single(env, seconds, seed=0):
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    actions = rng.uniform(low, high, size=(4096, low.size)).astype(np.float32)
    env.reset(seed=seed)
    steps, start = 0, time.perf_counter()
    while True:
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        steps += len(actions)
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return steps / elapsed


def vector(env, seconds, seed=0):
    rng = np.random.default_rng(seed)
    low, high = env.single_action_space.low, env.single_action_space.high
    batches = rng.uniform(low, high, size=(256, env.num_envs, low.size)).astype(np.float32)
    env.reset(seed=seed)
    steps, start = 0, time.perf_counter()
    while True:
        for actions in batches:
            env.step(actions)
        steps += batches.shape[0] * env.num_envs
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return steps / elapsed


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    args = parser.parse_args()
    rows = [
        ("farm AUV, one env (`farm_env.AuvEnv`)", single(farm_env.AuvEnv(), args.seconds)),
        ("farm AUV, vector env of 16 (`farm_env.AuvVectorEnv`)",
         vector(farm_env.AuvVectorEnv(16), args.seconds)),
        ("farm Pendulum, one env (`farm_env.PendulumEnv`)",
         single(farm_env.PendulumEnv(), args.seconds)),
        ("Gymnasium `Pendulum-v1`, `gymnasium.make` (wrappers included)",
         single(gymnasium.make("Pendulum-v1"), args.seconds)),
        ("Gymnasium `Pendulum-v1`, unwrapped",
         single(gymnasium.make("Pendulum-v1").unwrapped, args.seconds)),
    ]
    print("| env | steps/s |")
    print("|---|---|")
    for name, rate in rows:
        print(f"| {name} | {rate:,.0f} |")


if __name__ == "__main__":
    main()
