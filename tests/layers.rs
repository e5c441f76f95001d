//! The crate graph is the layer graph of ARCHITECTURE.md, and the Python wheel carries the
//! simulation and its pictures alone: read from Cargo's own view of the workspace.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

fn cargo(args: &[&str]) -> String {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let output = Command::new(cargo)
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    assert!(
        output.status.success(),
        "cargo {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).unwrap()
}

/// Each workspace crate's farm crates among its normal (non-dev) dependencies.
fn farm_dependencies() -> BTreeMap<String, BTreeSet<String>> {
    let metadata: serde_json::Value =
        serde_json::from_str(&cargo(&["metadata", "--format-version", "1", "--no-deps"])).unwrap();
    metadata["packages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|package| {
            let farm_crates = package["dependencies"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|d| d["kind"].is_null())
                .map(|d| d["name"].as_str().unwrap().to_string())
                .filter(|name| name.starts_with("farm"))
                .collect();
            (package["name"].as_str().unwrap().to_string(), farm_crates)
        })
        .collect()
}

#[test]
fn each_crate_depends_only_on_the_layers_below_it() {
    let set = |names: &[&str]| names.iter().map(|n| n.to_string()).collect::<BTreeSet<_>>();
    let expected: BTreeMap<String, BTreeSet<String>> = [
        ("farm-sim", set(&[])),
        ("farm-learn", set(&["farm-sim"])),
        ("farm-sweep", set(&["farm-sim", "farm-learn"])),
        ("farm-draw", set(&["farm-sim"])),
        (
            "farm-report",
            set(&["farm-sim", "farm-learn", "farm-sweep", "farm-draw"]),
        ),
        (
            "farm",
            set(&[
                "farm-sim",
                "farm-learn",
                "farm-sweep",
                "farm-draw",
                "farm-report",
            ]),
        ),
        ("farm-env", set(&["farm-sim", "farm-draw"])),
    ]
    .into_iter()
    .map(|(name, deps)| (name.to_string(), deps))
    .collect();
    assert_eq!(farm_dependencies(), expected);
}

#[test]
fn the_python_crate_links_no_store_runtime_command_line_or_svg_renderer() {
    let tree = cargo(&[
        "tree", "-p", "farm-env", "-e", "normal", "--prefix", "none", "--format", "{p}",
    ]);
    let crates: BTreeSet<&str> = tree
        .lines()
        .filter_map(|line| line.split_whitespace().next())
        .collect();
    assert!(
        crates.contains("farm-sim") && crates.contains("tiny-skia"),
        "{tree}"
    );
    for heavy in [
        "sqlx",
        "tokio",
        "clap",
        "resvg",
        "usvg",
        "farm-sweep",
        "farm-learn",
    ] {
        assert!(!crates.contains(heavy), "the wheel links {heavy}:\n{tree}");
    }
}
