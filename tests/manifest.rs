//! Manifest expansion, job identity and validation.

mod common;

use farm::algo::RunConfig;
use farm::farm::manifest::{Manifest, job_key};
use std::collections::BTreeSet;
use std::process::Command;

fn expand(text: &str) -> Vec<farm::farm::manifest::Job> {
    Manifest::parse(text).unwrap().expand().unwrap()
}

fn keys(text: &str) -> BTreeSet<String> {
    expand(text).into_iter().map(|j| j.key).collect()
}

const ABLATION: &str = r#"{
  "name": "ablation",
  "base": {"algorithm": "appo", "env": {"kind": "auv"}, "budget": {"episodes": 10}},
  "grid": {"appo.arms": ["arms6", "arms12"], "seed": {"range": [0, 3]}}
}"#;

#[test]
fn the_grid_is_crossed_in_a_fixed_order() {
    let jobs = expand(ABLATION);
    assert_eq!(jobs.len(), 6);
    let seen: Vec<(String, u64)> = jobs
        .iter()
        .map(|j| {
            (
                j.axes["appo.arms"].as_str().unwrap().to_string(),
                j.config.seed,
            )
        })
        .collect();
    assert_eq!(seen[0], ("arms6".into(), 0));
    assert_eq!(seen[5], ("arms12".into(), 2));
    assert_eq!(jobs[4].config.appo.arms.values().len(), 12);
    assert_eq!(jobs[0].config.budget.episodes, Some(10));
}

#[test]
fn keys_do_not_depend_on_key_order_or_on_which_axis_made_the_job() {
    let reordered = r#"{
      "grid": {"seed": {"range": [0, 3]}, "appo.arms": ["arms12", "arms6"]},
      "base": {"budget": {"episodes": 10}, "env": {"kind": "auv"}, "algorithm": "appo"},
      "name": "renamed_too"
    }"#;
    assert_eq!(keys(ABLATION), keys(reordered));
    // The same job written as a variant instead of a grid point has the same key.
    let as_variant = r#"{
      "name": "v", "include_base": false,
      "base": {"algorithm": "appo", "budget": {"episodes": 10}},
      "variants": [{"name": "six", "set": {"appo.arms": "arms6", "seed": 1}}]
    }"#;
    let key = expand(as_variant)[0].key.clone();
    assert!(keys(ABLATION).contains(&key));
    // Writing a default explicitly changes nothing: the key is of the resolved config.
    let explicit = ABLATION.replace(
        r#""budget": {"episodes": 10}"#,
        r#""budget": {"episodes": 10}, "ppo": {"clip_coef": 0.2}"#,
    );
    assert_eq!(keys(ABLATION), keys(&explicit));
}

#[test]
fn adding_a_seed_adds_exactly_one_job_per_group() {
    let more = ABLATION.replace(r#"{"range": [0, 3]}"#, r#"{"range": [0, 4]}"#);
    let (old, new) = (keys(ABLATION), keys(&more));
    assert!(old.is_subset(&new));
    assert_eq!(new.len() - old.len(), 2, "one new seed for each arm set");
}

#[test]
fn variants_replace_the_axes_they_set() {
    let comparison = r#"{
      "name": "comparison",
      "base": {"algorithm": "appo", "budget": {"episodes": 5}},
      "grid": {"seed": {"range": [0, 2]}, "appo.arms": ["arms6", "arms9"]},
      "variants": [{"name": "sac", "set": {"algorithm": "sac", "appo.arms": "arms6"}}]
    }"#;
    let jobs = expand(comparison);
    let sac: Vec<_> = jobs
        .iter()
        .filter(|j| j.variant.as_deref() == Some("sac"))
        .collect();
    assert_eq!(jobs.len(), 4 + 2);
    assert_eq!(sac.len(), 2, "SAC is crossed with the seeds only");
    assert!(sac.iter().all(|j| !j.axes.contains_key("appo.arms")));
}

#[test]
fn job_keys_are_stable() {
    // A fixed config's key must never change: stores key their rows by it.
    let config =
        farm::algo::RunConfig::defaults(farm::algo::Algorithm::Appo, farm::env::EnvKind::Pendulum);
    let key = job_key(&config);
    assert_eq!(key.len(), 32);
    assert_eq!(key, job_key(&config.clone()));
}

#[test]
fn keys_ignore_the_sections_an_algorithm_does_not_read() {
    use farm::algo::{Algorithm, RunConfig};
    use farm::env::EnvKind;
    let sac = RunConfig::defaults(Algorithm::Sac, EnvKind::Auv);
    let mut other = sac.clone();
    other.ppo.anneal_lr = !other.ppo.anneal_lr;
    other.appo.eval_episodes += 1;
    assert_eq!(job_key(&sac), job_key(&other));
    other.sac.batch_size += 1;
    assert_ne!(job_key(&sac), job_key(&other));

    let ppo = RunConfig::defaults(Algorithm::Ppo, EnvKind::Auv);
    let mut other = ppo.clone();
    other.sac.batch_size += 1;
    other.appo.eval_episodes += 1;
    assert_eq!(job_key(&ppo), job_key(&other));
    other.ppo.anneal_lr = !other.ppo.anneal_lr;
    assert_ne!(job_key(&ppo), job_key(&other));

    let appo = RunConfig::defaults(Algorithm::Appo, EnvKind::Auv);
    let mut other = appo.clone();
    other.sac.batch_size += 1;
    assert_eq!(job_key(&appo), job_key(&other));
    other.appo.eval_episodes += 1;
    assert_ne!(job_key(&appo), job_key(&other));
}

#[test]
fn bad_manifests_name_the_path_and_what_is_allowed() {
    let cases = [
        (
            r#"{"name": "x", "grid": {"seed": []}}"#,
            "grid.seed: an axis needs at least one value",
        ),
        (
            r#"{"name": "x", "base": {"algorithm": "dqn"}}"#,
            "algorithm",
        ),
        (
            r#"{"name": "x", "grid": {"env.difficulty": ["easy", "brutal"]}}"#,
            "unknown variant `brutal`",
        ),
        (
            r#"{"name": "x", "grid": {"appo.arms": ["arms7"]}}"#,
            "unknown arm set `arms7`",
        ),
        (
            r#"{"name": "x", "grid": {"ppo.learning_rat": [0.1]}}"#,
            "unknown field `learning_rat`",
        ),
        (
            r#"{"name": "x", "base": {"budget": {"episodes": 0}}}"#,
            "budget.episodes: must be positive",
        ),
        (
            r#"{"name": "x", "grid": {"seed": [1, 1]}}"#,
            "duplicate job",
        ),
        (r#"{"name": "x", "grdi": {}}"#, "unknown field `grdi`"),
        (
            r#"{"name": "x", "grid": {"seed": "0..5"}}"#,
            "an axis is a list of values",
        ),
        (r#"{"name": "x", "base": {"seed": "zero"}}"#, "seed"),
    ];
    for (text, expected) in cases {
        let error = Manifest::parse(text)
            .and_then(|m| m.expand())
            .unwrap_err()
            .to_string();
        assert!(
            error.contains(expected),
            "{text}: expected {expected:?} in {error:?}"
        );
    }
}

#[test]
fn the_shipped_experiments_expand_at_paper_settings() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/experiments");
    for (file, count) in [
        ("paper_comparison.json", 25),
        ("ablation_arms.json", 15),
        ("generalization.json", 15),
        ("quickstart.json", 6),
    ] {
        let text = std::fs::read_to_string(format!("{dir}/{file}")).unwrap();
        let jobs = expand(&text);
        assert_eq!(jobs.len(), count, "{file}");
        if file != "quickstart.json" {
            for job in &jobs {
                assert_eq!(
                    job.config.budget.episodes,
                    Some(1000),
                    "{file}: Table 1 budget"
                );
                assert_eq!(job.config.ppo.hidden, vec![256, 256]);
                let farm::env::EnvConfig::Auv(auv) = &job.config.env else {
                    panic!("{file} is on the AUV")
                };
                assert_eq!(auv.max_episode_steps, 2000);
            }
            let seeds: BTreeSet<u64> = jobs.iter().map(|j| j.config.seed).collect();
            assert_eq!(seeds.len(), 5, "{file}: five seeds");
        }
    }
}

#[test]
fn the_shipped_appo_as_written_variants_are_the_papers_equations() {
    // The reproduction's "APPO as written" is spelled out in the manifests; it must be
    // exactly `AppoConfig::as_written`, and the controls what they say they are.
    use farm::algo::appo::AppoConfig;
    use farm::algo::bandit::Selection;
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/experiments");
    for (file, variant) in [
        ("paper_comparison.json", "appo_as_written"),
        ("bandit_design.json", "as_written"),
    ] {
        let jobs = expand(&std::fs::read_to_string(format!("{dir}/{file}")).unwrap());
        let of = |name: &str| {
            jobs.iter()
                .find(|j| j.variant.as_deref() == Some(name))
                .unwrap_or_else(|| panic!("{file} has a variant {name}"))
        };
        assert_eq!(of(variant).config.appo, AppoConfig::as_written(), "{file}");
        let random = &of("random_clip").config.appo;
        assert_eq!(random.bandit.selection, Selection::Random, "{file}");
        assert_eq!(random.reward, AppoConfig::default().reward, "{file}");
    }
    let jobs = expand(&std::fs::read_to_string(format!("{dir}/paper_comparison.json")).unwrap());
    let ppo = jobs
        .iter()
        .find(|j| j.variant.as_deref() == Some("ppo"))
        .unwrap();
    assert_eq!(ppo.config.ppo.clip_coef, 0.2);
}

#[test]
fn plan_lists_jobs_and_rejects_bad_manifests_with_exit_2() {
    let farm = env!("CARGO_BIN_EXE_farm");
    let manifest = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/experiments/ablation_arms.json"
    );
    let output = Command::new(farm)
        .args(["plan", manifest, "--json"])
        .output()
        .unwrap();
    assert!(output.status.success());
    let plan: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(plan["jobs"].as_array().unwrap().len(), 15);
    // The config printed is the job's: read back, it hashes to the key printed beside it.
    for job in plan["jobs"].as_array().unwrap() {
        let config: RunConfig = serde_json::from_value(job["config"].clone()).unwrap();
        assert_eq!(job_key(&config), job["key"].as_str().unwrap());
    }

    let dir = common::scratch("bad-manifest");
    let bad = dir.join("bad.json");
    std::fs::write(&bad, r#"{"name": "x", "grid": {"seed": []}}"#).unwrap();
    let output = Command::new(farm)
        .args(["plan", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&output.stderr)
            .contains("grid.seed: an axis needs at least one value")
    );
}

#[test]
fn every_shipped_manifest_expands_under_the_name_of_its_file() {
    // `farm run experiments/X.json` is what the docs tell users to type: each must parse,
    // expand to jobs, and name its sweep after its file (the stores are read by sweep name).
    // Ten-seed extensions and shared jobs rely on keys, so a manifest that expands to the
    // same keys as another under another name is fine; an empty one is not.
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/experiments");
    let mut checked = 0;
    // The top level, and one level of folders (a family of manifests, as search_pendulum/).
    let mut paths: Vec<std::path::PathBuf> = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() && path.file_name().is_some_and(|n| n != "claims") {
            paths.extend(std::fs::read_dir(&path).unwrap().map(|e| e.unwrap().path()));
        } else {
            paths.push(path);
        }
    }
    for path in paths {
        if path.extension().and_then(|e| e.to_str()) != Some("json") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let manifest = Manifest::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let stem = path.file_stem().unwrap().to_str().unwrap();
        assert_eq!(manifest.name, stem, "{}", path.display());
        let jobs = manifest
            .expand()
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(!jobs.is_empty(), "{} expands to no job", path.display());
        checked += 1;
    }
    assert!(checked >= 25, "only {checked} manifests in {dir}");
}
