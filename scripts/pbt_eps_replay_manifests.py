#!/usr/bin/env python3
"""Writes experiments/pbt_eps/pbt_eps_replay_sSEED.json: PBT's schedule on a fresh seed.

For each finished PBT sweep pbt_eps_sSEED of results/pbt_eps.sqlite, reads its winner's
weights history from `farm report --search --format json` (`winner.replay`: the values
its weights started under and a `schedule` change at each generation where they passed
to a copy) and writes a manifest that runs that schedule as one PPO job on training seed
SEED + 10, which neither the search nor its population saw. scripts/pbt_eps_table.py
compares these runs with APPO and PPO on the same seeds (results/paper_twenty_seeds.sqlite).

    scripts/pbt_eps_replay_manifests.py [--farm target/release/farm] [--db results/pbt_eps.sqlite]
"""

import argparse
import json
import subprocess


def nested(dotted):
    """{"ppo.clip_coef": v} as {"ppo": {"clip_coef": v}}."""
    out = {}
    for path, value in dotted.items():
        node = out
        *parents, last = path.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
    return out


def merge(base, extra):
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            merge(base[key], value)
        else:
            base[key] = value
    return base


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--farm", default="target/release/farm")
    parser.add_argument("--db", default="results/pbt_eps.sqlite")
    args = parser.parse_args()
    for seed in range(10):
        sweep = f"pbt_eps_s{seed}"
        report = json.loads(subprocess.run(
            [args.farm, "report", "--search", "--db", args.db, "--sweep", sweep, "--format", "json"],
            check=True, capture_output=True, text=True).stdout)[0]
        winner = report["winner"]
        search = json.load(open(f"experiments/pbt_eps/{sweep}.json"))
        base = merge(json.loads(json.dumps(search["base"])), nested(winner["replay"]["set"]))
        base["seed"] = seed + 10
        base["schedule"] = winner["replay"]["schedule"]
        changes = ", ".join(
            f"{step['set']['ppo.clip_coef']} from episode {step['episodes']}"
            for step in winner["replay"]["schedule"])
        manifest = {
            "name": f"pbt_eps_replay_s{seed}",
            "description": (
                f"PBT's schedule on a fresh seed: the clip bound that pbt_eps_s{seed}'s winner "
                f"(member {winner['member']}) trained under, epsilon {winner['replay']['set']['ppo.clip_coef']} "
                f"from the start, then {changes or 'no change'}, replayed as one PPO run on "
                f"training seed {seed + 10} (written by scripts/pbt_eps_replay_manifests.py; "
                "compared with APPO and PPO on that seed by scripts/pbt_eps_table.py)."),
            "base": base,
        }
        with open(f"experiments/pbt_eps/pbt_eps_replay_s{seed}.json", "w") as f:
            json.dump(manifest, f, indent=2)
            f.write("\n")


if __name__ == "__main__":
    main()
