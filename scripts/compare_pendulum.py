#!/usr/bin/env python3
"""Drive `farm env rollout --env pendulum --actions -` from Python and compare every
step with a transcription of Gymnasium's Pendulum-v1 (gymnasium/envs/classic_control/
pendulum.py), step by step, through the stdin/stdout protocol.

Usage: scripts/compare_pendulum.py [PATH_TO_FARM] [--steps N] [--seed S]
Exits 0 when every step agrees to 1e-9, 1 otherwise. Needs only the standard library.
"""
import argparse
import json
import math
import random
import struct
import subprocess
import sys

G, M, L, DT, MAX_SPEED, MAX_TORQUE = 10.0, 1.0, 1.0, 0.05, 8.0, 2.0


def angle_normalize(x):
    return ((x + math.pi) % (2 * math.pi)) - math.pi


def gym_step(th, thdot, u):
    u = min(max(u, -MAX_TORQUE), MAX_TORQUE)
    costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * u**2
    newthdot = thdot + (3 * G / (2 * L) * math.sin(th) + 3.0 / (M * L**2) * u) * DT
    newthdot = min(max(newthdot, -MAX_SPEED), MAX_SPEED)
    return th + newthdot * DT, newthdot, -costs


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("farm", nargs="?", default="target/release/farm")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    rng = random.Random(args.seed)
    th, thdot = rng.uniform(-math.pi, math.pi), rng.uniform(-1.0, 1.0)
    # Torques beyond ±2 exercise the clip; large speeds exercise the speed clip.
    # farm's actions are f32: send values that f32 holds exactly, so both sides use one u.
    to_f32 = lambda x: struct.unpack("f", struct.pack("f", x))[0]
    actions = [to_f32(rng.uniform(-3.0, 3.0)) for _ in range(args.steps)]
    farm = subprocess.Popen(
        [args.farm, "env", "rollout", "--env", "pendulum", "--init-state", f"{th!r},{thdot!r}", "--actions", "-"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    first = json.loads(farm.stdout.readline())
    worst = max(abs(first["theta"] - th), abs(first["theta_dot"] - thdot))
    for step, u in enumerate(actions, start=1):
        farm.stdin.write(json.dumps([u]) + "\n")
        farm.stdin.flush()
        got = json.loads(farm.stdout.readline())
        th, thdot, reward = gym_step(th, thdot, u)
        error = max(abs(got["theta"] - th), abs(got["theta_dot"] - thdot), abs(got["reward"] - reward))
        worst = max(worst, error)
        if error > 1e-9:
            print(f"step {step}: farm {got['theta']}, {got['theta_dot']}, {got['reward']}; "
                  f"gymnasium {th}, {thdot}, {reward}", file=sys.stderr)
            farm.kill()
            return 1
        if got["truncated"]:
            break
    farm.stdin.close()
    farm.wait()
    print(f"{step} steps agree with Gymnasium's Pendulum-v1 (largest difference {worst:.1e})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
