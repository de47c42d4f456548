//! Helpers for the end-to-end tests: a throw-away project that shares this checkout's code,
//! built binaries and installed environment (by symlinks) but has its own `pipeline.yaml`,
//! `cache/`, lock files and published folders.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The checkout this test suite belongs to.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ is inside the repo").to_path_buf()
}

/// A temporary project.
pub struct Project {
    dir: tempfile::TempDir,
}

impl Project {
    /// A project running this checkout's `pipeline.yaml` and its named experiments.
    pub fn new() -> Project {
        let repo = repo();
        let runner = repo.join("target/release/flypipe");
        assert!(runner.exists(), "{} is missing: run the tests with `./flypipe test` (it builds the release binaries first)", runner.display());
        let dir = tempfile::tempdir().expect("temp dir");
        for shared in ["Cargo.toml", "Cargo.lock", "crates", "stages", "tests", "experiments", "target", ".venv", ".flypipe"] {
            let src = repo.join(shared);
            if src.exists() {
                std::os::unix::fs::symlink(&src, dir.path().join(shared)).expect("symlink");
            }
        }
        std::fs::copy(repo.join("pipeline.yaml"), dir.path().join("pipeline.yaml")).expect("copy pipeline.yaml");
        Project { dir }
    }

    /// The project folder.
    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    /// The runner as a command in this project (not started).
    pub fn command(&self, args: &[&str]) -> Command {
        let mut c = Command::new(repo().join("target/release/flypipe"));
        c.current_dir(self.path()).args(args).env("CI", "1");
        c
    }

    /// Runs the runner with `args`; returns (exit code, stdout + stderr).
    pub fn flypipe(&self, args: &[&str]) -> (i32, String) {
        let o = self.command(args).output().expect("start flypipe");
        (o.status.code().unwrap_or(-1), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
    }

    /// Like [`Project::flypipe`], failing the test on a non-zero exit.
    pub fn ok(&self, args: &[&str]) -> String {
        let (code, text) = self.flypipe(args);
        assert_eq!(code, 0, "flypipe {args:?} failed:\n{text}");
        text
    }

    /// The toy profile's lock file (`pipeline.toy.lock`: every end-to-end test runs `-p toy`)
    /// as JSON.
    pub fn lock(&self) -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(self.path().join("pipeline.toy.lock")).expect("pipeline.toy.lock")).expect("lock JSON")
    }

    /// An instance's manifest.
    pub fn manifest(&self, instance: &str) -> serde_json::Value {
        let key = self.lock()["instances"][instance]["key"].as_str().unwrap_or_else(|| panic!("{instance} not in pipeline.toy.lock")).to_string();
        serde_json::from_slice(&std::fs::read(self.entry(&key).join("manifest.json")).expect("manifest")).expect("manifest JSON")
    }

    /// The cache entry folder of a key.
    pub fn entry(&self, key: &str) -> PathBuf {
        self.path().join("cache/entries").join(key)
    }
}

/// The instances a run started (its `run     NAME` lines), in order.
pub fn ran(text: &str) -> Vec<String> {
    text.lines().filter_map(|l| l.strip_prefix("run     ")).map(|s| s.trim().to_string()).collect()
}

impl Default for Project {
    fn default() -> Self {
        Project::new()
    }
}

/// Whether a Slurm cluster answers (`scontrol ping`). Without one, a test that needs it says it
/// was skipped, unless `FLYPIPE_SLURM=required` (CI, after `scripts/slurm-local up`): then a
/// missing cluster fails it.
pub fn slurm_cluster() -> bool {
    let up = Command::new("scontrol").arg("ping").output().is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).contains("UP"));
    if !up {
        assert_ne!(std::env::var("FLYPIPE_SLURM").as_deref(), Ok("required"), "FLYPIPE_SLURM=required but no Slurm cluster answers `scontrol ping`");
        eprintln!("no Slurm cluster answers `scontrol ping`: the Slurm part is skipped (scripts/slurm-local up makes one)");
    }
    up
}

/// The project's Python (the set-up venv), for checking outputs open with pyarrow / safetensors.
pub fn python() -> PathBuf {
    repo().join(".venv/bin/python")
}

/// Debian's headless Chromium (`scripts/setup.sh` installs it), with every outside request made
/// to fail (`--host-resolver-rules`) and no background traffic; `None` only where
/// `FLYPIPE_SKIP_BROWSER=1` says the machine has no browser. Returns (stdout, stderr).
pub fn chromium(args: &[&str]) -> Option<(String, String)> {
    let exe = Path::new("/usr/bin/chromium");
    if !exe.exists() {
        assert_eq!(std::env::var("FLYPIPE_SKIP_BROWSER").as_deref(), Ok("1"), "{} is missing: run ./flypipe setup (it installs Debian's chromium), or set FLYPIPE_SKIP_BROWSER=1", exe.display());
        return None;
    }
    let profile = tempfile::tempdir().expect("browser profile dir");
    let o = Command::new(exe)
        .args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync"])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg("--host-resolver-rules=MAP * ~NOTFOUND")
        .args(args)
        .output()
        .expect("start chromium");
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "chromium {args:?} failed: {err}");
    Some((String::from_utf8_lossy(&o.stdout).to_string(), err))
}
