//! Learner diagnostics are what their definitions say: the KL estimators, clip fraction
//! and explained variance on hand-computed cases, and the records of short PPO, APPO and
//! SAC runs against the settings and counts that fix them.

use farm::algo::ppo::{clipped_surrogate, explained_variance};
use farm::algo::{
    self, Algorithm, Diagnostics, PpoDiagnostics, RunConfig, SacDiagnostics, TrainEvent,
    UpdateRecord,
};
use farm::env::EnvKind;
use std::ops::ControlFlow;

fn events(config: &RunConfig) -> Vec<TrainEvent> {
    let mut events = Vec::new();
    algo::train(config, &mut |event| {
        events.push(event);
        ControlFlow::Continue(())
    })
    .unwrap();
    events
}

fn updates(events: &[TrainEvent]) -> Vec<UpdateRecord> {
    events
        .iter()
        .filter_map(|e| match e {
            TrainEvent::Update(u) => Some(u.clone()),
            _ => None,
        })
        .collect()
}

fn ppo_diagnostics(records: &[UpdateRecord]) -> Vec<PpoDiagnostics> {
    records
        .iter()
        .map(|u| match &u.diagnostics {
            Diagnostics::Ppo(d) => d.clone(),
            other => panic!("a PPO run sent {other:?}"),
        })
        .collect()
}

/// log r = 0.1, −0.2, 0 with ε = 0.15: r = e^0.1 (inside the band), e^−0.2 = 0.8187
/// (|r − 1| = 0.181 > ε, clipped), 1. approx_kl = mean((r − 1) − log r) =
/// ((e^0.1 − 1.1) + (e^−0.2 − 0.8)) / 3; old_approx_kl = mean(−log r) = 0.1 / 3.
#[test]
fn the_kl_estimators_and_clip_fraction_follow_their_definitions() {
    let old = [-1.0f32, -0.5, -2.0];
    let new = [-0.9f32, -0.7, -2.0];
    let mut grad = [0.0f32; 3];
    let stats = clipped_surrogate(&new, &old, &[1.0, -1.0, 0.5], 0.15, &mut grad);
    let (r1, r2) = (farm::math::exp(0.1), farm::math::exp(-0.2));
    let approx_kl = ((r1 - 1.0 - 0.1) + (r2 - 1.0 + 0.2)) / 3.0;
    assert!(
        (stats.approx_kl as f64 - approx_kl).abs() < 1e-6,
        "{stats:?}"
    );
    assert!(
        (stats.old_approx_kl as f64 - 0.1 / 3.0).abs() < 1e-6,
        "{stats:?}"
    );
    assert_eq!(stats.clip_fraction, 1.0 / 3.0);
}

/// Var(R) = 1 for R = (1, −1, 1, −1); V = (1, −1, 0, 0) leaves R − V = (0, 0, 1, −1) of
/// variance ½: half the variance explained. A perfect critic explains all of it, a
/// constant one none, and constant returns leave it undefined.
#[test]
fn explained_variance_is_one_minus_the_residual_variance_share() {
    let returns = [1.0f32, -1.0, 1.0, -1.0];
    assert_eq!(explained_variance(&[1.0, -1.0, 0.0, 0.0], &returns), 0.5);
    assert_eq!(explained_variance(&returns, &returns), 1.0);
    assert_eq!(explained_variance(&[3.0; 4], &returns), 0.0);
    assert!(explained_variance(&[0.0, 1.0, 2.0, 3.0], &[2.0; 4]).is_nan());
}

fn small_ppo(algorithm: Algorithm) -> RunConfig {
    let mut config = RunConfig::defaults(algorithm, EnvKind::Pendulum);
    config.seed = 3;
    config.budget.env_steps = Some(1_024);
    config.ppo.hidden = vec![16];
    config.ppo.num_envs = 2;
    config.ppo.rollout = farm::algo::ppo::Rollout::Steps(128);
    config.ppo.minibatch_size = 64;
    config.ppo.update_epochs = 5;
    config.appo.arms = farm::algo::appo::Arms::List(vec![0.1, 0.3]);
    config.appo.eval_episodes = 1;
    config
}

/// 1024 steps in rollouts of 2 × 128 are four updates of 4 minibatches per epoch; without
/// `target_kl` every epoch runs, with a tiny one the first epoch's KL stops an update.
/// The learning rate anneals linearly with the budget left after each rollout (as SB3's
/// schedule does: the last update's is 0); ε is `clip_coef`.
#[test]
fn ppo_records_its_epochs_minibatches_learning_rate_and_clip_bound() {
    let mut config = small_ppo(Algorithm::Ppo);
    config.ppo.target_kl = None;
    config.ppo.learning_rate = 0.02;
    let records = updates(&events(&config));
    assert_eq!(records.len(), 4);
    let diagnostics = ppo_diagnostics(&records);
    for (i, (u, d)) in records.iter().zip(&diagnostics).enumerate() {
        assert_eq!(u.update, i as u64);
        assert_eq!(u.env_steps, 256 * (i as u64 + 1));
        assert_eq!((d.epochs, d.minibatches), (5, 20), "{d:?}");
        assert_eq!(d.clip, 0.2);
        // lr = (1 − env steps / 1024)·0.02, in f32 as Adam uses it.
        let lr = ((3 - i) as f32 / 4.0) * config.ppo.learning_rate;
        assert_eq!(
            d.learning_rate,
            lr.to_string().parse::<f64>().unwrap(),
            "{i}"
        );
        assert!(d.grad_norm > 0.0 && d.grad_norm.is_finite(), "{d:?}");
        assert!((0.0..=1.0).contains(&d.clip_fraction), "{d:?}");
        // (r − 1) − log r ≥ 0 for every sample.
        assert!(d.approx_kl >= 0.0, "{d:?}");
        assert!(d.explained_variance <= 1.0, "{d:?}");
        assert!(d.entropy.is_finite() && d.value_loss >= 0.0, "{d:?}");
    }
    // A step size of 0.02 moves the policy past ε = 0.2 within the epochs.
    assert!(diagnostics.iter().any(|d| d.clip_fraction > 0.0));

    // The last update's step size is 0: its policy never moves and all its epochs run.
    config.ppo.target_kl = Some(1e-9);
    let diagnostics = ppo_diagnostics(&updates(&events(&config)));
    for d in &diagnostics[..3] {
        assert_eq!((d.epochs, d.minibatches), (1, 4), "{d:?}");
        assert!(d.approx_kl > 1e-9, "{d:?}");
    }
    let last = &diagnostics[3];
    assert_eq!(
        (last.epochs, last.approx_kl, last.learning_rate),
        (5, 0.0, 0.0)
    );
}

/// APPO's record carries the arm the bandit pulled for that update.
#[test]
fn appo_records_the_clip_bound_its_bandit_chose() {
    let events = events(&small_ppo(Algorithm::Appo));
    let records = updates(&events);
    let pulls: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            TrainEvent::BanditPull(p) => Some(p.clone()),
            _ => None,
        })
        .collect();
    assert_eq!(records.len(), pulls.len());
    for (d, pull) in ppo_diagnostics(&records).iter().zip(&pulls) {
        assert_eq!(d.clip, pull.clip);
    }
    assert!(pulls.iter().any(|p| p.clip == 0.1) && pulls.iter().any(|p| p.clip == 0.3));
}

fn small_sac(autotune: bool) -> (RunConfig, Vec<SacDiagnostics>, Vec<u64>) {
    let mut config = RunConfig::defaults(Algorithm::Sac, EnvKind::Pendulum);
    config.seed = 4;
    config.budget.env_steps = Some(430);
    config.sac.hidden = vec![16];
    config.sac.batch_size = 16;
    config.sac.learning_starts = 100;
    config.sac.policy_frequency = 2;
    config.sac.autotune = autotune;
    config.sac.alpha = 0.3;
    config.sac.log_every = Some(50);
    let records = updates(&events(&config));
    let steps = records.iter().map(|u| u.env_steps).collect();
    let diagnostics = records
        .into_iter()
        .map(|u| match u.diagnostics {
            Diagnostics::Sac(d) => d,
            other => panic!("a SAC run sent {other:?}"),
        })
        .collect();
    (config, diagnostics, steps)
}

/// Learning starts at env step 100 (global step 100 is the 101st step), so steps 101–430
/// take 330 critic steps and, every second global step, two actor steps each: 330 actor
/// steps. Records come every 50 env steps and at the end of the budget.
#[test]
fn sac_records_every_log_every_steps_and_covers_every_gradient_step() {
    let (_, diagnostics, steps) = small_sac(true);
    assert_eq!(steps, [150, 200, 250, 300, 350, 400, 430]);
    assert_eq!(
        diagnostics.iter().map(|d| d.gradient_steps).sum::<u64>(),
        330
    );
    assert_eq!(diagnostics.iter().map(|d| d.actor_steps).sum::<u64>(), 330);
    for d in &diagnostics {
        assert!(d.qf1_loss >= 0.0 && d.qf2_loss >= 0.0, "{d:?}");
        assert!(d.mean_q.is_finite() && d.mean_log_prob.is_finite(), "{d:?}");
        assert!(d.alpha > 0.0 && d.alpha_loss.is_finite(), "{d:?}");
    }
    // α is tuned: it moves away from its initial 0.3.
    assert!(diagnostics.iter().all(|d| d.alpha != 0.3));
}

/// Without autotuning α stays at its setting and has no loss; the actor loss
/// α·log π − min Q then averages to α·mean log π − (a Q of the critics).
#[test]
fn sac_without_autotuning_keeps_alpha_and_reports_no_alpha_loss() {
    let (config, diagnostics, _) = small_sac(false);
    for d in &diagnostics {
        assert_eq!(d.alpha, config.sac.alpha as f64);
        assert_eq!(d.alpha_loss, 0.0);
    }
}
