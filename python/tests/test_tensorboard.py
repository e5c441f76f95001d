"""`farm export tensorboard` read back by TensorBoard's own reader: every episode,
evaluation, bandit pull and learner update of a small sweep is a scalar, the config a
text tensor."""

import json
import sqlite3
import subprocess

import pytest

# scripts/test.sh installs tensorboard: a missing reader fails here, it does not skip.
from tensorboard.backend.event_processing import event_accumulator
from tensorboard.plugins.hparams import plugin_data_pb2

from farm_binary import farm_bin


def run_small_sweep(tmp_path, name, variants, *run_args):
    """`farm run` of a tiny AUV sweep (APPO, seeds 0 and 1, plus `variants`); its store."""
    manifest = tmp_path / f"{name}.json"
    manifest.write_text(json.dumps({
        "name": name,
        "base": {"algorithm": "appo", "env": {"kind": "auv", "max_episode_steps": 60},
                 "budget": {"episodes": 6},
                 "ppo": {"hidden": [8], "rollout": {"steps": 64}},
                 "appo": {"arms": "arms6", "eval_episodes": 1},
                 "sac": {"hidden": [8], "batch_size": 16, "learning_starts": 50,
                         "log_every": 40}},
        "grid": {"seed": [0, 1]},
        "variants": variants,
    }))
    db = tmp_path / f"{name}.sqlite"
    subprocess.run([farm_bin(), "run", str(manifest), "--db", str(db), "--quiet", *run_args],
                   check=True)
    return db


# The diagnostic every record of a learner has, and the store's column for it.
UPDATE_TAG = {"ppo": "train/approx_kl", "appo": "train/approx_kl", "sac": "train/qf1_loss"}


def test_exported_runs_hold_every_episode_evaluation_pull_and_update(tmp_path):
    db = run_small_sweep(tmp_path, "tb", [{"name": "ppo", "set": {"algorithm": "ppo"}},
                                          {"name": "sac", "set": {"algorithm": "sac"}}])
    out = tmp_path / "logs"
    subprocess.run(
        [farm_bin(), "export", "tensorboard", "--db", str(db), "--out", str(out)], check=True
    )
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    runs = sorted((out / "tb").iterdir())
    assert len(runs) == 6, runs
    for run in runs:
        key_prefix = run.name.rsplit(",", 1)[1]
        (key,) = con.execute("SELECT key FROM jobs WHERE key LIKE ?", (key_prefix + "%",)).fetchone()
        count = lambda table: con.execute(f"SELECT COUNT(*) FROM {table} WHERE job = ?", (key,)).fetchone()[0]
        acc = event_accumulator.EventAccumulator(
            str(run), size_guidance={event_accumulator.SCALARS: 0, event_accumulator.TENSORS: 0}
        )
        acc.Reload()
        scalars = acc.Tags()["scalars"]
        returns = acc.Scalars("episode/return")
        assert len(returns) == count("episodes") == 6
        stored = [r for (r,) in con.execute(
            "SELECT episode_return FROM episodes WHERE job = ? ORDER BY episode", (key,))]
        assert [e.value for e in returns] == pytest.approx(stored, rel=1e-6)
        steps = [s for (s,) in con.execute(
            "SELECT env_steps FROM episodes WHERE job = ? ORDER BY episode", (key,))]
        assert [e.step for e in returns] == steps
        assert "episode/reward/goal" in scalars
        # Runs are named by their group's label, as the figures' legends name it.
        variant = run.name.split(",")[0].lower()
        assert count("updates") > 0
        updates = acc.Scalars(UPDATE_TAG[variant])
        assert len(updates) == count("updates")
        assert [e.step for e in updates] == [s for (s,) in con.execute(
            "SELECT env_steps FROM updates WHERE job = ? ORDER BY update_index", (key,))]
        if variant != "appo":
            assert "eval/mean_return" not in scalars and "bandit/clip" not in scalars
        else:
            assert count("evaluations") > 0
            assert len(acc.Scalars("eval/mean_return")) == count("evaluations")
            assert len(acc.Scalars("bandit/clip")) == count("bandit_pulls")
        config = acc.Tensors("config")[0].tensor_proto.string_val[0].decode()
        assert key in config and '"algorithm"' in config
        # The HParams plugin's session: the algorithm as a hyperparameter, the seeds of
        # one group one session group, and the end of a finished run.
        def plugin_data(tag):
            metadata = acc.SummaryMetadata(tag)
            assert metadata.plugin_data.plugin_name == "hparams"
            return plugin_data_pb2.HParamsPluginData.FromString(metadata.plugin_data.content)
        start = plugin_data("_hparams_/session_start_info").session_start_info
        assert start.hparams["algorithm"].string_value == variant
        assert "seed" not in start.hparams
        assert start.group_name.startswith(f"algorithm={variant}")
        assert plugin_data("_hparams_/session_end_info").session_end_info.status == 1


def test_a_live_run_writes_the_same_runs_and_its_updates(tmp_path):
    """`farm run --tensorboard DIR` writes while the jobs train: the same episodes,
    evaluations, pulls and updates as an export of the finished store."""
    live = tmp_path / "live-logs"
    db = run_small_sweep(tmp_path, "live", [], "--tensorboard", str(live))
    exported = tmp_path / "exported"
    subprocess.run([farm_bin(), "export", "tensorboard", "--db", str(db), "--out", str(exported)],
                   check=True)
    runs = sorted(p.name for p in (live / "live").iterdir())
    assert runs == sorted(p.name for p in (exported / "live").iterdir())
    assert len(runs) == 2
    for name in runs:
        read = []
        for root in (live, exported):
            acc = event_accumulator.EventAccumulator(
                str(root / "live" / name), size_guidance={event_accumulator.SCALARS: 0}
            )
            acc.Reload()
            read.append(acc)
        tags = read[0].Tags()["scalars"]
        assert sorted(tags) == sorted(read[1].Tags()["scalars"])
        for tag in ["episode/return", "episode/success", "eval/mean_return", "bandit/clip",
                    "train/approx_kl", "train/clip_fraction", "train/explained_variance"]:
            assert tag in tags, tag
        for tag in tags:
            a, b = (acc.Scalars(tag) for acc in read)
            assert [(e.step, e.value) for e in a] == [(e.step, e.value) for e in b], tag
