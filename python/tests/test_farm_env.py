"""The Gymnasium package against Gymnasium's own checks, Gymnasium's Pendulum-v1 and the
farm binary (FARM_BIN, or target/release/farm of this repository)."""

import json
import subprocess
import threading

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import farm_env

from farm_binary import farm_bin


@pytest.mark.parametrize("difficulty", ["easy", "medium", "hard"])
def test_auv_passes_gymnasiums_env_checker(difficulty):
    check_env(farm_env.AuvEnv(difficulty=difficulty, render_mode="rgb_array"), skip_render_check=False)


def test_pendulum_passes_gymnasiums_env_checker():
    check_env(farm_env.PendulumEnv())


def test_registered_ids_make_the_envs():
    env = gymnasium.make("farm/AUVNavigation-v0", difficulty="hard")
    assert env.unwrapped.config["difficulty"] == "hard"
    obs, info = env.reset(seed=3)
    assert obs.shape == env.observation_space.shape
    pendulum = gymnasium.make("farm/Pendulum-v1")
    assert pendulum.observation_space.shape == (3,)


def test_spaces_are_the_rust_specs_bounds():
    env = farm_env.AuvEnv()
    info = json.loads(subprocess.run([farm_bin(), "env", "info"], check=True,
                                     capture_output=True, text=True).stdout)
    low = [o["low"] for o in info["derived"]["observation"]]
    high = [o["high"] for o in info["derived"]["observation"]]
    assert np.array_equal(env.observation_space.low, np.asarray(low, np.float32))
    assert np.array_equal(env.observation_space.high, np.asarray(high, np.float32))
    assert [a["low"] for a in info["derived"]["action"]] == env.action_space.low.tolist()
    assert [a["high"] for a in info["derived"]["action"]] == env.action_space.high.tolist()


def test_pendulum_matches_gymnasiums_pendulum_step_for_step():
    ours = farm_env.PendulumEnv(config={"max_episode_steps": 1000})
    theirs = gymnasium.make("Pendulum-v1", max_episode_steps=1000).unwrapped
    ours.reset(seed=11)
    theirs.reset(seed=11)
    theirs.state = np.asarray(ours.state(), dtype=np.float64)
    rng = np.random.default_rng(5)
    for step in range(1000):
        action = rng.uniform(-2.5, 2.5, size=(1,)).astype(np.float32)  # some beyond the clip
        obs, reward, terminated, truncated, _ = ours.step(action)
        # The same action values as float64: given a float32 array, Gymnasium under NumPy 2
        # computes its torque term in float32 (NEP 50), and the free trajectories drift
        # apart by ~1e-8 a step (2.5e-4 after 1000 steps); the farm widens to f64 first.
        gym_obs, gym_reward, gym_terminated, _, _ = theirs.step(action.astype(np.float64))
        np.testing.assert_allclose(obs, gym_obs, atol=1e-5, rtol=0, err_msg=f"step {step}")
        assert abs(reward - gym_reward) <= 1e-5, f"step {step}: {reward} vs {gym_reward}"
        assert terminated == gym_terminated
        assert truncated == (step == 999)


def rollout_python(seed, actions, difficulty="easy"):
    env = farm_env.AuvEnv(difficulty=difficulty)
    obs, _ = env.reset(seed=seed)
    steps = [{"observation": obs, "state": env.state()}]
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        steps.append({"observation": obs, "reward": reward, "terminated": terminated,
                      "truncated": truncated, "info": info, "state": env.state()})
        if terminated or truncated:
            break
    return env, steps


@pytest.mark.parametrize("seed,difficulty", [(0, "easy"), (7, "hard")])
def test_auv_episode_equals_farm_env_rollout_bit_for_bit(tmp_path, seed, difficulty):
    rng = np.random.default_rng(seed)
    actions = np.stack([rng.uniform(0.0, 1.0, 400), rng.uniform(-1.6, 1.6, 400)], axis=1)
    actions = actions.astype(np.float32)
    env, ours = rollout_python(seed, actions, difficulty)
    path = tmp_path / "actions.jsonl"
    # repr of a float32 widened to float64 reads back as the same float32.
    path.write_text("".join(json.dumps([float(x) for x in a]) + "\n" for a in actions))
    out = subprocess.run([farm_bin(), "env", "rollout", "--seed", str(seed), "--difficulty",
                          difficulty, "--actions", str(path)],
                         check=True, capture_output=True, text=True).stdout
    theirs = [json.loads(line) for line in out.splitlines()]
    assert len(theirs) == len(ours), "episodes end at different steps"
    state_names = env.spec_farm["state_names"]
    for k, (a, b) in enumerate(zip(ours, theirs)):
        assert a["observation"].tolist() == np.asarray(b["observation"], np.float32).tolist(), k
        assert a["state"] == [b[name] for name in state_names], k
        if k == 0:
            continue
        assert a["reward"] == b["reward"], k
        assert (a["terminated"], a["truncated"]) == (b["terminated"], b["truncated"]), k
        assert a["info"]["outcome"] == b["outcome"], k
        assert a["info"]["targets_reached"] == b["targets_reached"], k
        assert a["info"]["reward_terms"] == b["reward_terms"], k


def test_training_env_option_selects_a_jobs_reset_stream():
    a, b = farm_env.AuvEnv(), farm_env.AuvEnv()
    rollout_start = a.reset(seed=4)[0]
    training_start = b.reset(seed=4, options={"training_env": 0})[0]
    assert not np.array_equal(rollout_start, training_start)
    again = farm_env.AuvEnv().reset(seed=4, options={"training_env": 0})[0]
    assert np.array_equal(training_start, again)


def test_reset_without_seed_continues_the_stream():
    env = farm_env.AuvEnv()
    first = env.reset(seed=2)[0]
    second = env.reset()[0]
    fresh = farm_env.AuvEnv()
    assert np.array_equal(fresh.reset(seed=2)[0], first)
    assert np.array_equal(fresh.reset()[0], second)


@pytest.mark.parametrize("config,field", [
    ({"sonar": {"beams": 0}}, "sonar.beams"),
    ({"sonar": {"bogus": 1}}, "sonar"),
    ({"no_such_key": 1}, "no_such_key"),
    ('{"difficulty": "easy", "difficulty": "hard"}', "difficulty"),
])
def test_bad_configs_raise_value_error_naming_the_field(config, field):
    with pytest.raises(ValueError, match=field.split(".")[0]) as error:
        farm_env.AuvEnv(config=config)
    assert "invalid config" in str(error.value)


def test_bad_constructor_arguments_raise():
    with pytest.raises(ValueError, match="difficulty"):
        farm_env.AuvEnv(difficulty="impossible")
    with pytest.raises(ValueError, match="render_mode"):
        farm_env.AuvEnv(render_mode="human")
    with pytest.raises(ValueError, match="cannot read config file"):
        farm_env.AuvEnv(config="/no/such/file.json")
    with pytest.raises(ValueError, match="num_envs"):
        farm_env.AuvVectorEnv(num_envs=0)


@pytest.mark.parametrize("action,message", [
    ([float("nan"), 0.0], "finite"),
    ([0.5, float("inf")], "finite"),
    ([0.5], "shape"),
    ([[0.5, 0.0]], "shape"),
    (["fast", "left"], "numbers"),
])
def test_bad_actions_raise_value_error(action, message):
    env = farm_env.AuvEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)
    env.step([0.5, 0.0])  # the env is still usable


def test_step_before_reset_and_after_the_end_raise():
    env = farm_env.AuvEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.5, 0.0])
    env = farm_env.PendulumEnv(config={"max_episode_steps": 2})
    env.reset(seed=0)
    env.step([0.0])
    assert env.step([0.0])[3]
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0])


def test_vector_env_equals_single_envs_with_next_step_autoreset():
    n, seed = 4, 20
    vec = farm_env.AuvVectorEnv(num_envs=n, config={"max_episode_steps": 30})
    singles = [farm_env.AuvEnv(config={"max_episode_steps": 30}) for _ in range(n)]
    obs, _ = vec.reset(seed=seed)
    single_obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(singles)]
    assert np.array_equal(obs, np.stack(single_obs))
    rng = np.random.default_rng(0)
    pending_reset = [False] * n
    resets_seen = 0
    for _ in range(80):
        actions = vec.action_space.sample().astype(np.float32)
        actions[:, 0] = rng.uniform(0, 1, n)
        obs, rewards, terminated, truncated, info = vec.step(actions)
        for i, env in enumerate(singles):
            if pending_reset[i]:
                expected = env.reset()[0]
                assert rewards[i] == 0.0 and not terminated[i] and not truncated[i]
                pending_reset[i] = False
                resets_seen += 1
            else:
                expected, reward, term, trunc, single_info = env.step(actions[i])
                assert rewards[i] == reward
                assert (terminated[i], truncated[i]) == (term, trunc)
                assert farm_env.OUTCOMES[info["outcome"][i]] == single_info["outcome"]
                assert info["progress"][i] == single_info["reward_terms"]["progress"]
                pending_reset[i] = term or trunc
            assert np.array_equal(obs[i], expected)
    assert resets_seen >= n  # every env went through at least one autoreset


def test_vector_env_releases_the_gil():
    """A Python thread runs while a vector step is inside Rust.

    With a switch interval far longer than the test, the interpreter never takes the GIL
    from the main thread: the counter can only run when the main thread gives the GIL up,
    which, in this loop of steps, only a released native call does. (The counter itself
    hands the GIL back at each time.sleep(0).)"""
    import sys
    import time

    vec = farm_env.AuvVectorEnv(num_envs=256)
    vec.reset(seed=0)
    actions = np.tile(np.asarray([[0.5, 0.0]], np.float32), (256, 1))
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(1)
            time.sleep(0)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(30.0)
    counter = threading.Thread(target=count)
    try:
        counter.start()
        before = len(ticks)
        for _ in range(20):
            vec.step(actions)
        during = len(ticks) - before
    finally:
        stop.set()
        sys.setswitchinterval(interval)
        counter.join()
    assert during >= 20, f"the counter ran {during} times during 20 steps"


def test_rgb_array_render_is_an_image():
    env = farm_env.AuvEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    # The default 40 m site at 20 px a metre, and its 4 px walls' outer half.
    assert frame.dtype == np.uint8 and frame.shape == (804, 804, 3)
    assert (frame[0, 0] == [0x1D, 0x35, 0x57]).all()  # a wall
    water = (frame == [0xEA, 0xF4, 0xFA]).all(axis=2).mean()
    assert 0.3 < water < 0.95, f"water covers {water:.0%} of the frame"
    for _ in range(20):
        env.step(np.ones(env.action_space.shape, dtype=np.float32))
    assert not np.array_equal(env.render(), frame), "the vehicle moved, the frame did not"


def test_an_env_steps_from_another_thread():
    # The native envs were `unsendable`: touching one from another thread raised
    # PanicException, which `except Exception` cannot catch. Now any thread may use it.
    env = farm_env.AuvEnv()
    env.reset(seed=0)
    result = {}

    def step():
        try:
            result["step"] = env.step(env.action_space.sample())
        except BaseException as error:  # noqa: BLE001 - the test reports what came
            result["error"] = repr(error)

    worker = threading.Thread(target=step)
    worker.start()
    worker.join()
    assert "step" in result, result
    obs, reward, terminated, truncated, info = result["step"]
    assert obs.shape == env.observation_space.shape


def test_too_many_envs_of_a_large_site_raise_memory_error_before_allocating():
    # 4096 envs of a 2 km site with a fine reachability grid: about 180 GiB of grids.
    config = json.dumps({"world": {"width": 2000.0, "height": 2000.0, "grid_resolution": 1.0}})
    with pytest.raises(MemoryError, match="reachability grids"):
        farm_env._native.VecSim("auv", 4096, config, None)


def test_rendering_a_huge_site_raises_value_error():
    config = json.dumps({"world": {"width": 10000.0, "height": 10000.0, "grid_resolution": 5.0}})
    env = farm_env._native.Sim("auv", config, None)
    env.reset()
    with pytest.raises(ValueError, match="too large to render"):
        env.render_rgb(1.0)
