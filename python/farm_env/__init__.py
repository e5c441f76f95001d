"""The farm's AUV navigation task and Pendulum-v1 as Gymnasium environments.

The simulation is the farm's own Rust code (``farm_env._native``); this module only
adapts it to Gymnasium's interfaces. Seeding follows the farm (docs/PYTHON.md):
``reset(seed=s)`` gives the episodes of ``farm env rollout --seed s``;
``reset(seed=s, options={"training_env": i})`` those of env ``i`` of a farm training
job with seed ``s``.

    import gymnasium, farm_env
    env = gymnasium.make("farm/AUVNavigation-v0", difficulty="hard")
    obs, info = env.reset(seed=0)
"""

from __future__ import annotations

import json
import os
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _native

__all__ = ["AuvEnv", "PendulumEnv", "AuvVectorEnv", "OUTCOMES"]

OUTCOMES: tuple[str, ...] = tuple(_native.OUTCOMES)
"""Names of the vector env's ``info["outcome"]`` codes, in code order."""


def _config_json(config: Any) -> str | None:
    """The env config as JSON text: a dict, a JSON string, or a path to a JSON file."""
    if config is None:
        return None
    if isinstance(config, dict):
        return json.dumps(config)
    if isinstance(config, (str, os.PathLike)):
        text = str(config)
        if text.lstrip().startswith("{"):
            return text
        try:
            with open(text, encoding="utf-8") as file:
                return file.read()
        except OSError as error:
            raise ValueError(f"cannot read config file {text!r}: {error}") from error
    raise TypeError(f"config must be a dict, JSON text or a file path, not {type(config).__name__}")


def _spaces(spec: dict) -> tuple[spaces.Box, spaces.Box]:
    observation = spaces.Box(
        low=np.asarray(spec["observation_low"], dtype=np.float32),
        high=np.asarray(spec["observation_high"], dtype=np.float32),
        dtype=np.float32,
    )
    action = spaces.Box(
        low=np.asarray(spec["action_low"], dtype=np.float32),
        high=np.asarray(spec["action_high"], dtype=np.float32),
        dtype=np.float32,
    )
    return observation, action


def _as_action(action: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.asarray(action, dtype=np.float32)
    except (TypeError, ValueError) as error:
        raise ValueError(f"action must be numbers of shape {shape}: {error}") from error
    if array.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {array.shape}")
    return np.ascontiguousarray(array)


class _FarmEnv(gymnasium.Env):
    """One farm environment; subclasses fix the kind."""

    _kind = ""

    def __init__(self, config: Any = None, difficulty: str | None = None,
                 render_mode: str | None = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported; use one of "
                f"{self.metadata['render_modes']} or None"
            )
        self._sim = _native.Sim(self._kind, _config_json(config), difficulty)
        self.spec_farm: dict = json.loads(self._sim.spec_json())
        """The farm's EnvSpec: names, bounds, reward terms, step limit, episode flags."""
        self.config: dict = json.loads(self._sim.config_json())
        """The resolved config (defaults filled in)."""
        self.observation_space, self.action_space = _spaces(self.spec_farm)
        self.render_mode = render_mode

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        training_env = options.pop("training_env", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}; known: ['training_env']")
        if seed is None and training_env is not None:
            raise ValueError("options['training_env'] needs a seed")
        if seed is not None:
            self._sim.seed(int(seed), None if training_env is None else int(training_env))
        elif not getattr(self, "_seeded", False):
            # Gymnasium's contract: unseeded, the first reset draws from entropy
            # (super().reset seeded np_random so).
            self._sim.seed(int(self.np_random.integers(0, 2**63)))
        self._seeded = True
        return self._sim.reset(), {}

    def step(self, action):
        action = _as_action(action, self.action_space.shape)
        observation, reward, terminated, truncated, info = self._sim.step(action)
        return observation, float(reward), terminated, truncated, info

    def state(self) -> list[float]:
        """The physical state, named by ``spec_farm["state_names"]``."""
        return self._sim.state()

    def set_state(self, state) -> np.ndarray:
        """Replaces the physical state of the episode in progress; returns the observation."""
        return self._sim.set_state([float(x) for x in state])


class AuvEnv(_FarmEnv):
    """The paper's AUV navigation task (docs/ENVIRONMENT.md).

    ``difficulty`` is the layout schedule ("easy", "medium", "hard") and overrides the
    config's; ``config`` is the JSON of ``farm env --config`` (a dict, JSON text or a
    path), unknown keys refused with the field's path as ``ValueError``. The observation
    is the env's own, done flag χ included (``spec_farm["episode_flags"]``: learners
    should ignore it, as the farm's do). ``render_mode="rgb_array"`` draws the site as
    ``farm env render`` does, without its text, cropped to the site (about 17 ms a frame).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    _kind = "auv"

    def __init__(self, difficulty: str = "easy", config: Any = None,
                 render_mode: str | None = None):
        super().__init__(config=config, difficulty=difficulty, render_mode=render_mode)

    def render(self):
        if self.render_mode == "rgb_array":
            return self._sim.render_rgb()
        return None


class PendulumEnv(_FarmEnv):
    """Gymnasium's Pendulum-v1, as the farm simulates it (for validating learners)."""

    metadata = {"render_modes": [], "render_fps": 30}
    _kind = "pendulum"

    def __init__(self, config: Any = None, render_mode: str | None = None):
        super().__init__(config=config, difficulty=None, render_mode=render_mode)


class AuvVectorEnv(VectorEnv):
    """``num_envs`` AUV envs stepped in Rust in one call, the GIL released.

    Autoreset is Gymnasium 1.x's default, next-step: the step after an env's episode ends
    resets it, ignores its action and returns reward 0, not terminated, not truncated.
    ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (as ``SyncVectorEnv`` does; a list
    gives each env its own). ``info`` holds arrays: ``outcome`` (codes into
    ``OUTCOMES``), ``targets_reached`` and one array per reward term.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 16, difficulty: str = "easy", config: Any = None,
                 kind: str = "auv"):
        self._sim = _native.VecSim(kind, int(num_envs), _config_json(config),
                                   difficulty if kind == "auv" else None)
        self.spec_farm: dict = json.loads(self._sim.spec_json())
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self.spec_farm)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._terms = list(self.spec_farm["reward_terms"])

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if options:
            raise ValueError(f"AuvVectorEnv.reset takes no options, got {sorted(options)}")
        if seed is None and not getattr(self, "_seeded", False):
            seed = int(np.random.SeedSequence().generate_state(1, np.uint64)[0] >> 1)
        if seed is not None:
            seeds = list(seed) if isinstance(seed, (list, tuple)) else [
                int(seed) + i for i in range(self.num_envs)]
            self._sim.seed([int(s) for s in seeds])
            self._seeded = True
        return self._sim.reset(), {}

    def step(self, actions):
        actions = _as_action(actions, self.action_space.shape)
        obs, rewards, terminated, truncated, outcomes, targets, terms = self._sim.step(actions)
        info: dict[str, Any] = {"outcome": outcomes, "targets_reached": targets}
        for k, name in enumerate(self._terms):
            info[name] = terms[:, k]
        return obs, rewards, terminated, truncated, info


gymnasium.register(id="farm/AUVNavigation-v0", entry_point="farm_env:AuvEnv")
gymnasium.register(id="farm/Pendulum-v1", entry_point="farm_env:PendulumEnv")
