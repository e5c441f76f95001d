//! `farm env info | rollout | render`.

use super::UsageError;
use super::common::choice;
use crate::algo::policy::PolicyScratch;
use crate::env::auv::AuvEnv;
use crate::env::auv::world::Difficulty;
use crate::env::{Env, EnvConfig, EnvKind, ResolveError, Step, wrap_angle};
use crate::plot::world::{Scene, render_svg};
use crate::rng::{self, ChaCha8Rng, Purpose};
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};
use rand::RngExt;
use serde_json::{Map, Value, json};
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum EnvCommand {
    /// Print the resolved config as JSON with derived values (r_m, observation layout,
    /// action bounds).
    Info(EnvSelection),
    /// Run one episode and write one JSON object per step to stdout.
    ///
    /// The first line (step 0) is the reset observation; every later line is a step.
    /// With `--actions -` the actions are read from stdin, one JSON array per line, so
    /// another program can drive the environment.
    Rollout(RolloutArgs),
    /// Draw the site, obstacles, start, targets and the sonar fan as SVG.
    Render(RenderArgs),
}

/// Which environment, with which config.
#[derive(Debug, Args)]
pub struct EnvSelection {
    /// The environment.
    #[arg(long, value_parser = choice(&EnvKind::ALL, EnvKind::as_str), default_value = "auv")]
    env: EnvKind,
    /// A JSON file with config overrides; missing fields keep their defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// AUV layout schedule (overrides the config file's `difficulty`).
    #[arg(long, value_parser = choice(&Difficulty::ALL, Difficulty::as_str))]
    difficulty: Option<Difficulty>,
}

#[derive(Debug, Args)]
pub struct RolloutArgs {
    #[command(flatten)]
    selection: EnvSelection,
    /// Seed of the layout, reset and action streams.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Built-in policy, used when `--actions` is not given.
    #[arg(long, value_enum, default_value_t = Policy::Random)]
    policy: Policy,
    /// Read actions from FILE (or `-` for stdin), one JSON array per line.
    #[arg(long, value_name = "FILE|-")]
    actions: Option<String>,
    /// Stop after this many steps even if the episode goes on.
    #[arg(long)]
    steps: Option<u32>,
    /// Exact initial state after the reset, comma-separated or a JSON array: AUV
    /// `x,y,theta[,u,v,r]`, Pendulum `theta,theta_dot`.
    #[arg(long, value_name = "VALUES", allow_hyphen_values = true)]
    init_state: Option<String>,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    #[command(flatten)]
    selection: EnvSelection,
    /// Seed of the layout and reset streams (default 0, or the job's seed with
    /// --policy-from-job).
    #[arg(long)]
    seed: Option<u64>,
    /// Draw the layout of this episode (0-based), to see medium and hard re-draws.
    #[arg(long, default_value_t = 0)]
    episode: u64,
    /// Also run the episode with this policy and draw its path.
    #[arg(long, value_enum, conflicts_with = "policy_from_job")]
    policy: Option<Policy>,
    /// Drive the episode with the final policy of this finished job (key or unique
    /// prefix) from --db, on that job's env config (acting deterministically).
    #[arg(long, value_name = "KEY")]
    policy_from_job: Option<String>,
    /// The store for --policy-from-job.
    #[arg(long, default_value = super::common::DEFAULT_STORE)]
    db: PathBuf,
    /// Where to write the SVG.
    #[arg(long, default_value = "results/world.svg")]
    out: PathBuf,
}

/// A built-in policy for rollouts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Policy {
    /// Uniform random actions within the bounds.
    Random,
    /// The all-zero action.
    Zero,
    /// AUV only: steer at the current target, slowing while the bearing is large.
    TowardTarget,
}

pub fn run(command: EnvCommand) -> Result<()> {
    match command {
        EnvCommand::Info(selection) => info(&selection),
        EnvCommand::Rollout(args) => rollout(&args),
        EnvCommand::Render(args) => render(&args),
    }
}

/// The config of the selected environment, resolved from defaults, file and flags.
fn resolve(selection: &EnvSelection) -> Result<EnvConfig> {
    let overrides = match &selection.config {
        Some(path) => Some(super::common::read_json(path, "config")?),
        None => None,
    };
    EnvConfig::resolve(selection.env, overrides, selection.difficulty).map_err(|e| match e {
        ResolveError::Parse(e) => {
            let path = selection
                .config
                .as_ref()
                .expect("only a file's overrides can fail to parse");
            anyhow::Error::new(e).context(format!("in config {}", path.display()))
        }
        ResolveError::Invalid(e) => {
            let name = match selection.env {
                EnvKind::Auv => "AUV",
                EnvKind::Pendulum => "Pendulum",
            };
            anyhow::Error::new(e).context(format!("invalid {name} config"))
        }
        ResolveError::DifficultyNeedsAuv => {
            UsageError("--difficulty applies to --env auv only".into()).into()
        }
    })
}

fn info(selection: &EnvSelection) -> Result<()> {
    let config = resolve(selection)?;
    let (config_json, mut derived) = match &config {
        EnvConfig::Auv(c) => {
            let mass = crate::env::auv::vehicle::Vehicle::new(c.vehicle.params());
            let m = mass.mass_matrix();
            let derived = json!({
                "detection_range_m": c.sonar.detection_range(),
                "noise_level_db": c.sonar.noise_level_db(),
                "attenuation_db_per_km": c.sonar.attenuation_db_per_km(),
                "vehicle": c.vehicle.params(),
                "mass_matrix_diagonal": [m[(0, 0)], m[(1, 1)], m[(2, 2)]],
                "beam_angles_deg": c.sonar.beam_angles().iter().map(|a| a.to_degrees()).collect::<Vec<_>>(),
            });
            (serde_json::to_value(c)?, derived)
        }
        EnvConfig::Pendulum(c) => (serde_json::to_value(c)?, json!({})),
    };
    let env = config.build(0)?;
    let spec = env.spec();
    let observation: Vec<Value> = (0..spec.observation_dim())
        .map(|i| {
            json!({"index": i, "name": spec.observation_names[i],
                   "low": spec.observation_low[i], "high": spec.observation_high[i]})
        })
        .collect();
    let action: Vec<Value> = (0..spec.action_dim())
        .map(|i| json!({"name": spec.action_names[i], "low": spec.action_low[i], "high": spec.action_high[i]}))
        .collect();
    let derived = derived
        .as_object_mut()
        .expect("derived values are an object");
    derived.insert("observation".into(), Value::Array(observation));
    derived.insert("action".into(), Value::Array(action));
    derived.insert("reward_terms".into(), json!(spec.reward_terms));
    derived.insert("state".into(), json!(spec.state_names));
    let report = json!({"env": selection.env, "config": config_json, "derived": derived});
    let mut stdout = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut stdout, &report)?;
    writeln!(stdout)?;
    Ok(())
}

/// Where a rollout's actions come from.
#[allow(clippy::large_enum_variant)] // one per command; boxing buys nothing
enum ActionSource {
    Policy(Policy, ChaCha8Rng),
    /// A trained policy, acting deterministically.
    Learned(crate::algo::Policy, PolicyScratch),
    Lines {
        reader: Box<dyn BufRead>,
        name: String,
        line: usize,
    },
}

impl ActionSource {
    /// The next action into `action`, or `None` when the input is exhausted.
    fn next(
        &mut self,
        env: &dyn Env,
        observation: &[f32],
        action: &mut [f32],
    ) -> Result<Option<()>> {
        match self {
            ActionSource::Policy(policy, rng) => {
                let spec = env.spec();
                match policy {
                    Policy::Zero => action.fill(0.0),
                    Policy::Random => {
                        for (i, a) in action.iter_mut().enumerate() {
                            *a = rng.random_range(spec.action_low[i]..=spec.action_high[i]);
                        }
                    }
                    Policy::TowardTarget => toward_target(env, observation, action),
                }
                Ok(Some(()))
            }
            ActionSource::Learned(policy, scratch) => {
                policy.as_ref().act(observation, 1, scratch, action);
                Ok(Some(()))
            }
            ActionSource::Lines { reader, name, line } => loop {
                let mut text = String::new();
                if reader
                    .read_line(&mut text)
                    .with_context(|| format!("failed to read actions from {name}"))?
                    == 0
                {
                    return Ok(None);
                }
                *line += 1;
                if text.trim().is_empty() {
                    continue;
                }
                let values: Vec<f32> = serde_json::from_str(&text).map_err(|e| {
                    UsageError(format!(
                        "{name}:{line}: expected a JSON array of numbers: {e}"
                    ))
                })?;
                if values.len() != action.len() {
                    bail!(UsageError(format!(
                        "{name}:{line}: expected {} action values ({}), got {}",
                        action.len(),
                        env.spec().action_names.join(", "),
                        values.len()
                    )));
                }
                action.copy_from_slice(&values);
                return Ok(Some(()));
            },
        }
    }
}

/// Steers at the current target: turn rate proportional to the bearing, speed falling
/// with it, full speed when dead ahead. No obstacle avoidance: a baseline, not a pilot.
fn toward_target(env: &dyn Env, observation: &[f32], action: &mut [f32]) {
    let spec = env.spec();
    let bearing = observation[spec.observation_dim() - 2] as f64 * std::f64::consts::PI;
    let (v_max, omega_max) = (spec.action_high[0] as f64, spec.action_high[1] as f64);
    action[0] = (v_max * crate::math::cos(bearing).max(0.0)) as f32;
    action[1] = (2.0 * bearing).clamp(-omega_max, omega_max) as f32;
}

fn parse_state(text: &str) -> Result<Vec<f64>> {
    let trimmed = text.trim();
    let values = if trimmed.starts_with('[') {
        serde_json::from_str::<Vec<f64>>(trimmed)
            .map_err(|e| UsageError(format!("--init-state: {e}")))?
    } else {
        trimmed
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| UsageError(format!("--init-state {text:?}: {e}")))?
    };
    Ok(values)
}

fn rollout(args: &RolloutArgs) -> Result<()> {
    let kind = args.selection.env;
    if args.actions.is_none() && args.policy == Policy::TowardTarget && kind != EnvKind::Auv {
        bail!(UsageError("--policy toward-target needs --env auv".into()));
    }
    let mut env = resolve(&args.selection)?.build(args.seed)?;
    let mut source = match &args.actions {
        Some(name) if name == "-" => ActionSource::Lines {
            reader: Box::new(BufReader::new(std::io::stdin())),
            name: "stdin".into(),
            line: 0,
        },
        Some(path) => ActionSource::Lines {
            reader: Box::new(BufReader::new(
                std::fs::File::open(path)
                    .with_context(|| format!("failed to open actions file {path}"))?,
            )),
            name: path.clone(),
            line: 0,
        },
        None => ActionSource::Policy(args.policy, rng::stream(args.seed, Purpose::ActionSampling)),
    };
    let spec = env.spec().clone();
    let mut observation = vec![0.0f32; spec.observation_dim()];
    let mut action = vec![0.0f32; spec.action_dim()];
    env.reset(
        &mut rng::stream(args.seed, Purpose::EnvReset),
        &mut observation,
    );
    if let Some(text) = &args.init_state {
        let state = parse_state(text)?;
        env.set_state(&state, &mut observation)
            .map_err(|e| UsageError(format!("--init-state: {e}")))?;
    }

    let mut out = BufWriter::new(std::io::stdout().lock());
    write_step(&mut out, env.as_ref(), 0, &observation, None, None)?;
    out.flush()?;
    // A program driving the env over stdin waits for each answer before its next action.
    let interactive = matches!(source, ActionSource::Lines { .. });
    let limit = args.steps.unwrap_or(u32::MAX);
    let mut step_index = 0;
    while step_index < limit {
        if source
            .next(env.as_ref(), &observation, &mut action)?
            .is_none()
        {
            break;
        }
        let step = env.step(&action, &mut observation);
        step_index += 1;
        write_step(
            &mut out,
            env.as_ref(),
            step_index,
            &observation,
            Some(&action),
            Some(&step),
        )?;
        if interactive {
            out.flush()?;
        }
        if step.done() {
            break;
        }
    }
    out.flush()?;
    Ok(())
}

fn write_step(
    out: &mut impl Write,
    env: &dyn Env,
    index: u32,
    observation: &[f32],
    action: Option<&[f32]>,
    step: Option<&Step>,
) -> Result<()> {
    let spec = env.spec();
    let mut record = Map::new();
    record.insert("step".into(), json!(index));
    record.insert("observation".into(), json!(observation));
    record.insert("action".into(), json!(action));
    record.insert("reward".into(), json!(step.map_or(0.0, |s| s.reward)));
    let terms: Map<String, Value> = spec
        .reward_terms
        .iter()
        .enumerate()
        .map(|(i, name)| {
            (
                name.clone(),
                json!(step.map_or(0.0, |s| s.info.reward_terms[i])),
            )
        })
        .collect();
    record.insert("reward_terms".into(), Value::Object(terms));
    record.insert(
        "terminated".into(),
        json!(step.is_some_and(|s| s.terminated)),
    );
    record.insert("truncated".into(), json!(step.is_some_and(|s| s.truncated)));
    record.insert(
        "outcome".into(),
        json!(step.map_or("running", |s| s.info.outcome.as_str())),
    );
    record.insert(
        "targets_reached".into(),
        json!(step.map_or(0, |s| s.info.targets_reached)),
    );
    for (name, value) in spec.state_names.iter().zip(env.state()) {
        record.insert(name.clone(), json!(value));
    }
    serde_json::to_writer(&mut *out, &Value::Object(record))?;
    writeln!(out)?;
    Ok(())
}

fn render(args: &RenderArgs) -> Result<()> {
    super::output::check_output(&args.out, Some(&args.db))?;
    let (env_config, seed, learned) = match &args.policy_from_job {
        Some(key) => {
            let (key, mut run, policy) = super::eval_cmd::stored_job(&args.db, key)?;
            // --difficulty draws the job's policy on another schedule's layouts.
            if let (EnvConfig::Auv(auv), Some(difficulty)) =
                (&mut run.env, args.selection.difficulty)
            {
                auv.difficulty = difficulty;
            }
            (run.env, args.seed.unwrap_or(run.seed), Some((key, policy)))
        }
        None => (resolve(&args.selection)?, args.seed.unwrap_or(0), None),
    };
    let EnvConfig::Auv(config) = env_config else {
        bail!(UsageError(
            "render draws the AUV site: use --env auv (or a job trained on it)".into()
        ));
    };
    let difficulty = config.difficulty;
    let mut env = AuvEnv::new(config, seed)?;
    let mut reset_rng = rng::stream(seed, Purpose::EnvReset);
    let mut observation = vec![0.0f32; env.spec().observation_dim()];
    for _ in 0..=args.episode {
        env.reset(&mut reset_rng, &mut observation);
    }
    let title = format!(
        "AUV site: {} difficulty, seed {}, episode {} (layout {}), {} obstacles",
        difficulty.as_str(),
        seed,
        args.episode,
        env.layout_epoch(),
        env.obstacles().len()
    );
    let mut scene = Scene::from_env(&env, title);
    let source = match (learned, args.policy) {
        (Some((key, policy)), _) => Some((
            ActionSource::Learned(policy, PolicyScratch::default()),
            format!("job {}", &key[..12.min(key.len())]),
        )),
        (None, Some(policy)) => Some((
            ActionSource::Policy(policy, rng::stream(seed, Purpose::ActionSampling)),
            policy
                .to_possible_value()
                .map(|v| v.get_name().to_string())
                .unwrap_or_default(),
        )),
        (None, None) => None,
    };
    if let Some((mut source, name)) = source {
        let mut action = vec![0.0f32; env.spec().action_dim()];
        let mut points = vec![[scene.pose[0], scene.pose[1]]];
        let outcome = loop {
            source.next(&env, &observation, &mut action)?;
            let step = env.step(&action, &mut observation);
            points.push(step.info.position);
            if step.done() {
                break step.info.outcome;
            }
        };
        scene.paths.push(crate::plot::world::ScenePath {
            points,
            colour: crate::plot::world::PATH_COLOUR,
            label: "path".into(),
            start_mark: false,
        });
        scene.title.push_str(&format!(", {name} path: {outcome}"));
    }
    super::output::write_output(&args.out, render_svg(&scene).as_bytes(), Some(&args.db))?;
    eprintln!(
        "farm: wrote {} (heading {:.1}°)",
        args.out.display(),
        wrap_angle(scene.pose[2]).to_degrees()
    );
    Ok(())
}
