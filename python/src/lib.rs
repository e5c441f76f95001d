//! `farm_env._native`: the farm's environments behind a small Python-facing API.
//!
//! The Python package (`farm_env/__init__.py`) wraps these classes in `gymnasium.Env` and
//! `gymnasium.vector.VectorEnv`. Everything that decides a trajectory — config parsing and
//! validation, the layout seed, the reset stream, the physics — is the farm's own code,
//! called here exactly as `farm env rollout` calls it, so an episode through Python is the
//! farm's episode bit for bit.
//!
//! Seeding (docs/PYTHON.md): `seed(s)` builds the env with layout seed `s` and draws its
//! resets from `rng::stream(s, EnvReset)`, which is `farm env rollout --seed s`;
//! `seed(s, training_env=i)` draws them from `rng::substream(s, EnvReset, i)` instead,
//! which is env `i` of a `farm train`/`farm run` job with seed `s`.

use farm_draw::world::{Scene, render_frame};
use farm_sim::config::{self, ConfigError};
use farm_sim::env::auv::{AuvConfig, AuvEnv};
use farm_sim::env::pendulum::{Pendulum, PendulumConfig};
use farm_sim::env::{Env, EnvConfig, EnvKind, EnvSpec, Outcome, ResolveError, Step};
use farm_sim::rng::{self, ChaCha8Rng, Purpose};
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyMemoryError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A config error as Python's `ValueError`, naming the field (`sonar.beams: …`).
fn config_error(error: ConfigError) -> PyErr {
    PyValueError::new_err(format!("invalid config: {error}"))
}

/// The resolved, validated config of one environment: defaults ← `config_json` ←
/// `difficulty`, as `farm env --config FILE --difficulty D` resolves it.
#[derive(Clone)]
#[allow(clippy::large_enum_variant)] // one per env; boxing buys nothing
enum Resolved {
    Auv(AuvConfig),
    Pendulum(PendulumConfig),
}

impl Resolved {
    fn parse(kind: &str, config_json: Option<&str>, difficulty: Option<&str>) -> PyResult<Self> {
        let kind: EnvKind = serde_json::from_value(serde_json::Value::String(kind.into()))
            .map_err(|_| {
                PyValueError::new_err(format!(
                    "unknown env kind {kind:?}: use \"auv\" or \"pendulum\""
                ))
            })?;
        let difficulty = difficulty
            .map(|name| {
                serde_json::from_value(serde_json::Value::String(name.into())).map_err(|_| {
                    PyValueError::new_err(format!(
                        "unknown difficulty {name:?}: use \"easy\", \"medium\" or \"hard\""
                    ))
                })
            })
            .transpose()?;
        let overrides = config_json
            .map(config::from_str::<serde_json::Value>)
            .transpose()
            .map_err(config_error)?;
        match EnvConfig::resolve(kind, overrides, difficulty) {
            Ok(EnvConfig::Auv(config)) => Ok(Resolved::Auv(config)),
            Ok(EnvConfig::Pendulum(config)) => Ok(Resolved::Pendulum(config)),
            Err(ResolveError::Parse(e) | ResolveError::Invalid(e)) => Err(config_error(e)),
            Err(ResolveError::DifficultyNeedsAuv) => Err(PyValueError::new_err(
                "difficulty applies to the AUV env only",
            )),
        }
    }

    fn build(&self, layout_seed: u64) -> PyResult<Built> {
        Ok(match self {
            Resolved::Auv(c) => {
                Built::Auv(AuvEnv::new(c.clone(), layout_seed).map_err(config_error)?)
            }
            Resolved::Pendulum(c) => {
                Built::Pendulum(Pendulum::new(c.clone()).map_err(config_error)?)
            }
        })
    }

    fn to_json(&self) -> String {
        match self {
            Resolved::Auv(c) => serde_json::to_string(c),
            Resolved::Pendulum(c) => serde_json::to_string(c),
        }
        .expect("configs serialise")
    }
}

/// A built environment; concrete so the AUV can be drawn.
#[allow(clippy::large_enum_variant)] // one per env; boxing buys nothing
enum Built {
    Auv(AuvEnv),
    Pendulum(Pendulum),
}

impl Built {
    fn env(&mut self) -> &mut dyn Env {
        match self {
            Built::Auv(env) => env,
            Built::Pendulum(env) => env,
        }
    }

    fn spec(&self) -> &EnvSpec {
        match self {
            Built::Auv(env) => env.spec(),
            Built::Pendulum(env) => env.spec(),
        }
    }
}

/// The reset stream of seed `seed`: `farm env rollout`'s, or a training job's env `i`.
fn reset_stream(seed: u64, training_env: Option<u64>) -> ChaCha8Rng {
    match training_env {
        None => rng::stream(seed, Purpose::EnvReset),
        Some(i) => rng::substream(seed, Purpose::EnvReset, i),
    }
}

/// Refuses an action of the wrong length or with a non-finite value (the Rust env would
/// clip NaN to the lower bound; from Python that is a bug worth hearing about).
fn check_action(action: &[f32], spec: &EnvSpec, row: Option<usize>) -> PyResult<()> {
    let at = row.map_or(String::new(), |r| format!(" (env {r})"));
    if action.len() != spec.action_dim() {
        return Err(PyValueError::new_err(format!(
            "action{at} must have {} values ({}), got {}",
            spec.action_dim(),
            spec.action_names.join(", "),
            action.len()
        )));
    }
    if let Some((i, value)) = action.iter().enumerate().find(|(_, a)| !a.is_finite()) {
        return Err(PyValueError::new_err(format!(
            "action{at} component {i} ({}) is {value}: actions must be finite",
            spec.action_names[i]
        )));
    }
    Ok(())
}

/// One environment, stepped from Python.
#[pyclass(module = "farm_env._native")]
struct Sim {
    config: Resolved,
    env: Built,
    reset_rng: ChaCha8Rng,
    observation: Vec<f32>,
    /// Set by a step that ended the episode; cleared by `reset`.
    done: bool,
    reset_once: bool,
}

#[pymethods]
impl Sim {
    /// `kind` is "auv" or "pendulum"; `config_json` the env's config (the JSON of
    /// `farm env --config`); `difficulty` overrides the AUV config's. Seeded with 0.
    #[new]
    #[pyo3(signature = (kind, config_json=None, difficulty=None))]
    fn new(kind: &str, config_json: Option<&str>, difficulty: Option<&str>) -> PyResult<Self> {
        let config = Resolved::parse(kind, config_json, difficulty)?;
        let env = config.build(0)?;
        let observation = vec![0.0; env.spec().observation_dim()];
        Ok(Sim {
            config,
            env,
            reset_rng: reset_stream(0, None),
            observation,
            done: false,
            reset_once: false,
        })
    }

    /// The `EnvSpec` (names, bounds, reward terms, step limit, episode flags) as JSON.
    fn spec_json(&self) -> String {
        serde_json::to_string(self.env.spec()).expect("specs serialise")
    }

    /// The resolved config as JSON.
    fn config_json(&self) -> String {
        self.config.to_json()
    }

    /// Rebuilds the env on layout seed `seed` with a fresh reset stream (see the module
    /// doc); the next `reset` starts episode 0 of the schedule.
    #[pyo3(signature = (seed, training_env=None))]
    fn seed(&mut self, seed: u64, training_env: Option<u64>) -> PyResult<()> {
        self.env = self.config.build(seed)?;
        self.reset_rng = reset_stream(seed, training_env);
        self.done = false;
        self.reset_once = false;
        Ok(())
    }

    /// Starts the next episode and returns its first observation.
    fn reset<'py>(&mut self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        self.env
            .env()
            .reset(&mut self.reset_rng, &mut self.observation);
        self.done = false;
        self.reset_once = true;
        PyArray1::from_slice(py, &self.observation)
    }

    /// One step: (observation, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        if !self.reset_once || self.done {
            return Err(PyRuntimeError::new_err(
                "call reset() before step(): the episode has not started or has ended",
            ));
        }
        let action = action.as_slice()?;
        check_action(action, self.env.spec(), None)?;
        let step = self.env.env().step(action, &mut self.observation);
        self.done = step.done();
        let info = step_info(py, self.env.spec(), &step)?;
        Ok((
            PyArray1::from_slice(py, &self.observation),
            step.reward,
            step.terminated,
            step.truncated,
            info,
        ))
    }

    /// The physical state, named by the spec's `state_names`.
    fn state(&mut self) -> Vec<f64> {
        self.env.env().state().to_vec()
    }

    /// Replaces the physical state of the episode in progress; returns the observation.
    fn set_state<'py>(
        &mut self,
        py: Python<'py>,
        state: Vec<f64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        if !self.reset_once {
            return Err(PyRuntimeError::new_err("call reset() before set_state()"));
        }
        self.env
            .env()
            .set_state(&state, &mut self.observation)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(PyArray1::from_slice(py, &self.observation))
    }

    /// The site as `farm env render` draws it, without its text (title, grid labels,
    /// legend), as an RGB array (height, width, 3), at `scale` pixels per drawing pixel.
    /// AUV only.
    #[pyo3(signature = (scale=1.0))]
    fn render_rgb<'py>(&self, py: Python<'py>, scale: f32) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let Built::Auv(env) = &self.env else {
            return Err(PyValueError::new_err("only the AUV env can be rendered"));
        };
        let scene = Scene::from_env(env, format!("episode {}", env.episodes_started()));
        let frame = render_frame(&scene, scale).map_err(PyValueError::new_err)?;
        PyArray1::from_vec(py, frame.rgb).reshape([frame.height, frame.width, 3])
    }
}

/// A step's info: the reward terms by name, the outcome, targets reached, position.
fn step_info<'py>(py: Python<'py>, spec: &EnvSpec, step: &Step) -> PyResult<Bound<'py, PyDict>> {
    let info = PyDict::new(py);
    let terms = PyDict::new(py);
    for (name, value) in spec.reward_terms.iter().zip(step.info.reward_terms) {
        terms.set_item(name, value)?;
    }
    info.set_item("reward_terms", terms)?;
    info.set_item("outcome", step.info.outcome.as_str())?;
    info.set_item("targets_reached", step.info.targets_reached)?;
    info.set_item("position", step.info.position.to_vec())?;
    Ok(info)
}

/// Outcome codes of the vector env's `outcome` array, in this order.
const OUTCOMES: [&str; 4] = ["running", "goal", "collision", "timeout"];

fn outcome_code(outcome: Outcome) -> u8 {
    match outcome {
        Outcome::Running => 0,
        Outcome::Goal => 1,
        Outcome::Collision => 2,
        Outcome::Timeout => 3,
    }
}

/// N environments stepped in one call with the GIL released, with Gymnasium 1.x's
/// default autoreset (next step): the step after an episode ends resets that env, ignores
/// its action and reports reward 0, not terminated, not truncated.
#[pyclass(module = "farm_env._native")]
struct VecSim {
    config: Resolved,
    envs: Vec<Built>,
    reset_rngs: Vec<ChaCha8Rng>,
    observations: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    outcomes: Vec<u8>,
    targets_reached: Vec<u32>,
    reward_terms: Vec<f64>,
    needs_reset: Vec<bool>,
    reset_once: bool,
}

#[pymethods]
impl VecSim {
    #[new]
    #[pyo3(signature = (kind, num_envs, config_json=None, difficulty=None))]
    fn new(
        kind: &str,
        num_envs: usize,
        config_json: Option<&str>,
        difficulty: Option<&str>,
    ) -> PyResult<Self> {
        if num_envs == 0 || num_envs > 4096 {
            return Err(PyValueError::new_err(format!(
                "num_envs must be in [1, 4096], got {num_envs}"
            )));
        }
        let config = Resolved::parse(kind, config_json, difficulty)?;
        // Each AUV env keeps a reachability grid of its site (a u32 label per cell and a
        // search queue of up to one index per cell): 4096 envs of a 2 km site asked for
        // far more than the machine has and aborted the interpreter. Refuse first.
        if let Resolved::Auv(auv) = &config {
            let w = &auv.world;
            let cells =
                (w.width / w.grid_resolution).ceil() * (w.height / w.grid_resolution).ceil();
            let needed = num_envs as f64 * cells * 12.0;
            if let Some(available) = farm_sim::host::available_memory()
                && needed > available as f64
            {
                return Err(PyMemoryError::new_err(format!(
                    "{num_envs} envs of a {} x {} m site at grid_resolution {} need about {:.1} GiB for their reachability grids, more than the {:.1} GiB available: use fewer envs, a smaller site or a coarser world.grid_resolution",
                    w.width,
                    w.height,
                    w.grid_resolution,
                    needed / (1u64 << 30) as f64,
                    available as f64 / (1u64 << 30) as f64
                )));
            }
        }
        let envs = (0..num_envs as u64)
            .map(|i| config.build(i))
            .collect::<PyResult<Vec<_>>>()?;
        let (d, a, t) = {
            let spec = envs[0].spec();
            (
                spec.observation_dim(),
                spec.action_dim(),
                spec.reward_terms.len(),
            )
        };
        Ok(VecSim {
            config,
            reset_rngs: (0..num_envs as u64)
                .map(|i| reset_stream(i, None))
                .collect(),
            envs,
            observations: vec![0.0; num_envs * d],
            actions: vec![0.0; num_envs * a],
            rewards: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            outcomes: vec![0; num_envs],
            targets_reached: vec![0; num_envs],
            reward_terms: vec![0.0; num_envs * t],
            needs_reset: vec![false; num_envs],
            reset_once: false,
        })
    }

    fn spec_json(&self) -> String {
        serde_json::to_string(self.envs[0].spec()).expect("specs serialise")
    }

    /// Seeds env `i` with `seeds[i]`, as `Sim.seed` does.
    fn seed(&mut self, seeds: Vec<u64>) -> PyResult<()> {
        if seeds.len() != self.envs.len() {
            return Err(PyValueError::new_err(format!(
                "expected {} seeds, got {}",
                self.envs.len(),
                seeds.len()
            )));
        }
        for (i, &seed) in seeds.iter().enumerate() {
            self.envs[i] = self.config.build(seed)?;
            self.reset_rngs[i] = reset_stream(seed, None);
        }
        self.reset_once = false;
        Ok(())
    }

    /// Resets every env; returns the observations (num_envs, obs_dim).
    fn reset<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let d = self.envs[0].spec().observation_dim();
        let (envs, rngs, observations) =
            (&mut self.envs, &mut self.reset_rngs, &mut self.observations);
        py.detach(|| {
            for ((env, rng), obs) in envs.iter_mut().zip(rngs).zip(observations.chunks_mut(d)) {
                env.env().reset(rng, obs);
            }
        });
        self.needs_reset.fill(false);
        self.reset_once = true;
        PyArray1::from_slice(py, &self.observations).reshape([self.envs.len(), d])
    }

    /// Steps every env with its row of `actions` (num_envs, act_dim). Returns
    /// (observations, rewards, terminated, truncated, outcome codes, targets reached,
    /// reward terms (num_envs, terms)); outcome codes index `OUTCOMES`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<u8>>,
        Bound<'py, PyArray1<u32>>,
        Bound<'py, PyArray2<f64>>,
    )> {
        if !self.reset_once {
            return Err(PyRuntimeError::new_err("call reset() before step()"));
        }
        let n = self.envs.len();
        let spec = self.envs[0].spec();
        let (d, a, t) = (
            spec.observation_dim(),
            spec.action_dim(),
            spec.reward_terms.len(),
        );
        let shape = actions.shape();
        if shape != [n, a] {
            return Err(PyValueError::new_err(format!(
                "actions must have shape ({n}, {a}), got {shape:?}"
            )));
        }
        let view = actions.as_array();
        for (i, row) in view.outer_iter().enumerate() {
            let row: Vec<f32> = row.iter().copied().collect();
            check_action(&row, spec, Some(i))?;
            self.actions[i * a..(i + 1) * a].copy_from_slice(&row);
        }
        let VecSim {
            envs,
            reset_rngs,
            observations,
            actions,
            rewards,
            terminated,
            truncated,
            outcomes,
            targets_reached,
            reward_terms,
            needs_reset,
            ..
        } = self;
        py.detach(|| {
            for i in 0..n {
                let env = envs[i].env();
                let obs = &mut observations[i * d..(i + 1) * d];
                if needs_reset[i] {
                    env.reset(&mut reset_rngs[i], obs);
                    needs_reset[i] = false;
                    rewards[i] = 0.0;
                    (terminated[i], truncated[i]) = (false, false);
                    outcomes[i] = 0;
                    targets_reached[i] = 0;
                    reward_terms[i * t..(i + 1) * t].fill(0.0);
                    continue;
                }
                let step = env.step(&actions[i * a..(i + 1) * a], obs);
                rewards[i] = step.reward;
                (terminated[i], truncated[i]) = (step.terminated, step.truncated);
                outcomes[i] = outcome_code(step.info.outcome);
                targets_reached[i] = step.info.targets_reached;
                reward_terms[i * t..(i + 1) * t].copy_from_slice(&step.info.reward_terms[..t]);
                needs_reset[i] = step.done();
            }
        });
        Ok((
            PyArray1::from_slice(py, &self.observations).reshape([n, d])?,
            PyArray1::from_slice(py, &self.rewards),
            PyArray1::from_slice(py, &self.terminated),
            PyArray1::from_slice(py, &self.truncated),
            PyArray1::from_slice(py, &self.outcomes),
            PyArray1::from_slice(py, &self.targets_reached),
            PyArray1::from_slice(py, &self.reward_terms).reshape([n, t])?,
        ))
    }
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Sim>()?;
    m.add_class::<VecSim>()?;
    m.add("OUTCOMES", OUTCOMES.to_vec())?;
    Ok(())
}
