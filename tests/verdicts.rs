//! `farm verdicts` through the binary: the rule of `report::verdicts` applied to a real
//! store's comparisons, and the errors a bad claims file gets.

mod common;

use common::{farm, run_command, scratch};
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
