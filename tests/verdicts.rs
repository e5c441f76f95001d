//! `farm verdicts` through the binary: the rule of `report::verdicts` applied to a real
//! store's comparisons, and the errors a bad claims file gets.

mod common;

use common::{farm, farm_ok, run_command, scratch};
use std::path::Path;

/// `farm verdicts` decides each claim of a claims file by the rule of
/// `report::verdicts::decide` on the comparison it prints, and refuses a file naming a
/// group the sweep lacks (listing the ones it has) or a direction it does not know.
#[test]
fn verdicts_apply_one_rule_to_every_claim_of_a_claims_file() {
    let dir = scratch("verdicts");
    let manifest = dir.join("ten.json");
    std::fs::write(
        &manifest,
        r#"{"name": "ten", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
            "budget": {"env_steps": 1000}, "ppo": {"hidden": [16, 16]}},
            "grid": {"seed": {"range": [0, 10]}},
            "variants": [{"name": "appo", "set": {"algorithm": "appo", "appo.arms": [0.1, 0.2]}}]}"#,
    )
    .unwrap();
    let db = dir.join("store.sqlite");
    assert!(
        run_command(&manifest, &db, "2")
            .output()
            .unwrap()
            .status
            .success()
    );
    let claims = |x: &str, direction: &str| {
        let path = dir.join("claims.json");
        std::fs::write(
            &path,
            format!(
                r#"{{"readings": [{{"name": "test", "db": "{}", "claims": [
                    {{"claim": "C1 final", "sweep": "ten", "x": "{x}", "y": "PPO", "window": "last100",
                      "measure": "return", "direction": "{direction}", "family": "C1"}},
                    {{"claim": "C4", "sweep": "ten", "x": "{x}", "y": "PPO", "window": "0-3",
                      "measure": "variance", "direction": "less", "family": "C4"}}]}}]}}"#,
                db.display()
            ),
        )
        .unwrap();
        path
    };
    let verdicts = |path: &Path, format: &str| {
        farm()
            .args(["verdicts", path.to_str().unwrap(), "--format", format])
            .output()
            .unwrap()
    };
    let output = verdicts(&claims("APPO", "greater"), "json");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let cells: Vec<serde_json::Value> = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(cells.len(), 2);
    for (cell, direction) in cells.iter().zip([
        farm::report::verdicts::Direction::Greater,
        farm::report::verdicts::Direction::Less,
    ]) {
        assert_eq!(cell["pairs"], 10, "{cell}");
        let f = |name: &str| cell[name].as_f64().unwrap();
        assert!(
            f("low") <= f("effect") && f("effect") <= f("high"),
            "{cell}"
        );
        // Alone in its family, a claim's Holm p is its own.
        assert_eq!(f("p_holm"), f("p"), "{cell}");
        let decided =
            farm::report::verdicts::decide(10, f("low"), f("high"), f("p_holm"), direction);
        assert_eq!(cell["verdict"], decided.as_str(), "{cell}");
    }
    let markdown = verdicts(&claims("APPO", "greater"), "md");
    let table = String::from_utf8_lossy(&markdown.stdout);
    assert!(
        table.contains("| test | C1 final | ten | last100 | return | APPO > PPO | 10 |"),
        "{table}"
    );

    let wrong_group = verdicts(&claims("SAC", "greater"), "md");
    let stderr = String::from_utf8_lossy(&wrong_group.stderr);
    assert_eq!(wrong_group.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("no group SAC") && stderr.contains("PPO, APPO"),
        "{stderr}"
    );
    let wrong_direction = verdicts(&claims("APPO", "bigger"), "md");
    let stderr = String::from_utf8_lossy(&wrong_direction.stderr);
    assert_eq!(wrong_direction.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("bigger"), "{stderr}");
}

/// REPRODUCTION.md's verdicts table is what the committed stores give: `--check` passes on
/// the committed document, and fails naming the line once one number in it is changed.
#[test]
fn the_reproduction_verdicts_table_is_the_committed_stores() {
    let root = env!("CARGO_MANIFEST_DIR");
    let check = |doc: &str| {
        farm()
            .current_dir(root)
            .args(["verdicts", "experiments/claims/paper.json", "--check", doc])
            .output()
            .unwrap()
    };
    let output = check("results/REPRODUCTION.md");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let dir = scratch("verdicts-check");
    let doc = std::fs::read_to_string(Path::new(root).join("results/REPRODUCTION.md")).unwrap();
    let changed = doc.replacen("| 20 | 15 | +182 [", "| 20 | 15 | +183 [", 1);
    assert_ne!(changed, doc, "the first reading's C1 early cell moved");
    let copy = dir.join("REPRODUCTION.md");
    std::fs::write(&copy, changed).unwrap();
    let output = check(copy.to_str().unwrap());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("+183 ["), "{stderr}");
}

/// The tuned reading runs each search's winner: every job of a tuned variant has the
/// resolved config of its search's winning trial but for the seed, on a seed the search
/// never trained on, and the committed stores hold the committed manifests. A search
/// with no winner yet has no tuned variant, so a finished search that the comparison
/// does not follow fails here.
#[test]
fn the_tuned_comparisons_run_their_searches_winners() {
    use farm::farm::store::Store;
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // (comparison manifest, its store, variant, search sweep, the search's store)
    let tuned = [
        (
            "tuned_comparison",
            "tuned.sqlite",
            "ppo_tuned",
            "tuned_ppo_search",
            "tuned.sqlite",
        ),
        (
            "tuned_comparison",
            "tuned.sqlite",
            "appo_tuned",
            "tuned_appo_search",
            "tuned.sqlite",
        ),
        (
            "tuned_sac_comparison",
            "tuned_sac_comparison.sqlite",
            "ppo_tuned",
            "tuned_ppo_search",
            "tuned.sqlite",
        ),
        (
            "tuned_sac_comparison",
            "tuned_sac_comparison.sqlite",
            "appo_tuned",
            "tuned_appo_search",
            "tuned.sqlite",
        ),
        (
            "tuned_sac_comparison",
            "tuned_sac_comparison.sqlite",
            "sac_tuned",
            "tuned_sac_search",
            "tuned_sac.sqlite",
        ),
    ];
    let without_seed = |config: &str| {
        let mut config: serde_json::Value = serde_json::from_str(config).unwrap();
        let seed = config["seed"].as_i64().unwrap();
        config.as_object_mut().unwrap().remove("seed");
        (config, seed)
    };
    for (comparison, comparison_db, variant, search, search_db) in tuned {
        let output = farm_ok(&[
            "report",
            "--search",
            "--db",
            root.join("results").join(search_db).to_str().unwrap(),
            "--sweep",
            search,
            "--format",
            "json",
        ]);
        let report: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
        let winner = &report[0]["winner"];
        let manifest_path = root.join(format!("experiments/{comparison}.json"));
        let manifest: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&manifest_path).unwrap()).unwrap();
        let in_manifest = manifest["variants"]
            .as_array()
            .unwrap()
            .iter()
            .any(|v| v["name"] == variant);
        if winner.is_null() {
            assert!(
                !in_manifest,
                "{comparison} runs {variant}, but {search} has no winner yet"
            );
            continue;
        }
        assert!(
            in_manifest,
            "{search} has a winner; {comparison} should run it as {variant}"
        );
        let search_store = Store::open_read_only(&root.join("results").join(search_db)).unwrap();
        let key = winner["key"].as_str().unwrap();
        let (_, winner_config) = search_store.jobs_by_key_prefix(key).unwrap().remove(0);
        let (winner_config, tuning_seed) = without_seed(&winner_config);

        let store = Store::open_read_only(&root.join("results").join(comparison_db)).unwrap();
        let stored: serde_json::Value =
            serde_json::from_str(&store.manifest(comparison).unwrap().unwrap()).unwrap();
        assert_eq!(
            stored, manifest,
            "{comparison_db} holds another {comparison} than experiments/{comparison}.json: \
             rerun it with farm run"
        );
        let jobs: Vec<_> = store
            .jobs(comparison)
            .unwrap()
            .into_iter()
            .filter(|j| j.variant.as_deref() == Some(variant))
            .collect();
        assert_eq!(jobs.len(), 10, "{comparison}'s {variant} runs ten seeds");
        for job in jobs {
            let (_, config) = store.jobs_by_key_prefix(&job.key).unwrap().remove(0);
            let (config, seed) = without_seed(&config);
            assert_eq!(
                config, winner_config,
                "{comparison}'s {variant} seed {seed} is not {search}'s winner"
            );
            assert_ne!(seed, tuning_seed, "{variant} runs on the tuning seed");
        }
    }
}
