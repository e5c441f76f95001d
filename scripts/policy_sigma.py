#!/usr/bin/env python3
"""Per variant of a sweep: each seed's final exploration sigma and last-100 success.

sigma is the mean over the action dimensions of exp(log_std) of the run's stored final
policy (a Gaussian policy's state-independent standard deviation, in unit action space;
the blob's JSON header carries log_std, docs/STORE.md). Reads the store read-only;
prints the Markdown table of docs/LEARNERS.md, "What keeps PPO from converging". SAC's
policies have no fixed sigma and are left out.

    scripts/policy_sigma.py results/learning.sqlite ppo_auv_hypotheses
"""
import json
import math
import struct
import sys

from sweep_runs import finished_runs

MAGIC = b"FARMPOL\x00"


def log_std(blob: bytes):
    """The policy's log_std, or None for a policy without one (SAC's squashed)."""
    if blob[:8] != MAGIC:
        raise ValueError("not a farm policy blob")
    (header_len,) = struct.unpack("<I", blob[12:16])
    header = json.loads(blob[16 : 16 + header_len])
    return header.get("log_std") if header.get("type") == "gaussian" else None


def main() -> int:
    con, runs = finished_runs(__doc__)
    variants = {}
    for key, group, _, seed in runs:
        row = con.execute("SELECT policy FROM policies WHERE job = ?", (key,)).fetchone()
        if row is None:
            print(f"{group} seed {seed} ({key[:12]}) has no stored policy", file=sys.stderr)
            return 1
        logs = log_std(row[0])
        if logs is None:
            continue
        (success,) = con.execute(
            """SELECT AVG(outcome = 'goal') FROM episodes WHERE job = ? AND episode >=
               (SELECT MAX(episode) FROM episodes WHERE job = ?) - 99""",
            (key, key),
        ).fetchone()
        sigma = sum(math.exp(x) for x in logs) / len(logs)
        variants.setdefault(group, []).append((seed, sigma, success))
    if not variants:
        print("no Gaussian policies in the sweep (SAC's have no fixed sigma)", file=sys.stderr)
        return 1
    seeds = sorted({seed for runs in variants.values() for seed, _, _ in runs})
    print(f"| variant | final σ, seeds {seeds[0]}–{seeds[-1]} (last-100 success) |")
    print("|---|---|")
    for variant, runs in variants.items():
        cells = ", ".join(f"{sigma:.2f} ({success * 100:.0f} %)" for _, sigma, success in sorted(runs))
        print(f"| {variant} | {cells} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
