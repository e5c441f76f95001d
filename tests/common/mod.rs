//! What the integration tests share: the `farm` binary, scratch directories that remove
//! themselves, and running a command that must succeed.

// Each test binary compiles this module and uses a part of it.
#![allow(dead_code)]

use std::ops::Deref;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The `farm` binary of this build, not yet run.
pub fn farm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_farm"))
}

/// Runs `farm ARGS` to completion.
pub fn farm_output(args: &[&str]) -> Output {
    farm().args(args).output().expect("the farm binary runs")
}

/// Runs `farm ARGS`, which must succeed; returns its output.
pub fn farm_ok(args: &[&str]) -> Output {
    let output = farm_output(args);
    assert!(
        output.status.success(),
        "farm {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// A fresh directory under cargo's scratch space for integration tests
/// (`target/tmp`), named after the test binary's process and `name`. It is removed when
/// dropped, unless the test is failing, so that what a failed test left can be read.
pub struct Scratch(PathBuf);

/// A new, empty [`Scratch`] directory.
pub fn scratch(name: &str) -> Scratch {
    let dir =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("farm-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a scratch directory");
    Scratch(dir)
}

impl Deref for Scratch {
    type Target = Path;

    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// One PPO, one APPO and one SAC job on Pendulum, each a couple of seconds long: jobs
/// long enough to stop, kill and resume mid-training. Written to `dir/long.json`.
pub fn long_jobs_manifest(dir: &Path) -> PathBuf {
    let text = r#"{"name": "long", "base": {"algorithm": "ppo", "env": {"kind": "pendulum"},
        "budget": {"env_steps": 300000}, "ppo": {"hidden": [32, 32]},
        "sac": {"hidden": [32, 32], "batch_size": 64, "learning_starts": 500},
        "appo": {"arms": [0.1, 0.2]}},
        "grid": {"seed": {"range": [0, 1]}},
        "variants": [{"name": "appo", "set": {"algorithm": "appo"}},
                     {"name": "sac", "set": {"algorithm": "sac", "budget": {"env_steps": 8000}}}]}"#;
    let path = dir.join("long.json");
    std::fs::write(&path, text).unwrap();
    path
}

/// `farm run MANIFEST --db DB --jobs N --quiet`, not yet started.
pub fn run_command(manifest: &Path, db: &Path, jobs: &str) -> Command {
    let mut command = farm();
    command.args([
        "run",
        manifest.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
        "--jobs",
        jobs,
        "--quiet",
    ]);
    command
}

/// Runs `statements` on the store file with Python's sqlite3, `?1` bound to `key` (for a store in a state
/// the farm's own API cannot make, such as another process's claim).
pub fn sql(db: &Path, statements: &str, key: &str) {
    let done = Command::new("python3")
        .args([
            "-c",
            "import sqlite3, sys; c = sqlite3.connect(sys.argv[1]); \
             [c.execute(s, (sys.argv[3],)) for s in sys.argv[2].split(';') if s.strip()]; c.commit()",
            db.to_str().unwrap(),
            statements,
            key,
        ])
        .status()
        .unwrap();
    assert!(done.success(), "python3's sqlite3 failed");
}
