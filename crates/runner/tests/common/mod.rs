//! Shared by the runner's end-to-end tests: fixture projects in temporary folders whose stages
//! run `tests/fixture/stage.py` (it speaks the job protocol), and small helpers.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

pub const BIN: &str = env!("CARGO_BIN_EXE_flypipe");

pub struct Project {
    pub dir: tempfile::TempDir,
}

/// a -> b[seed=1,2] -> c (published), and d independent of a.
pub const PIPELINE: &str = r#"version: 1
default_profile: demo
stages:
  a:
    desc: the source
    cmd: [python3, stage.py]
    code: [stage.py]
    params: {value: hello, constant: false, sleep: 0}
  b:
    cmd: [python3, stage.py]
    code: [stage.py]
    deps: [a]
    params: {value: b, lr: 1.0e-4}
    matrix: {seed: [1, 2]}
  c:
    cmd: [python3, stage.py]
    code: [stage.py, c_extra.txt]
    deps: [b]
    params: {value: c, fail: false}
    publish: figures
  d:
    cmd: [python3, stage.py]
    code: [stage.py]
    params: {value: d}
profiles:
  demo: {}
  toy: {b.matrix.seed: [1], a.value: toy}
"#;

impl Project {
    pub fn new(pipeline: &str) -> Project {
        let dir = tempfile::tempdir().unwrap();
        std::fs::copy(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixture/stage.py"), dir.path().join("stage.py")).unwrap();
        std::fs::write(dir.path().join("c_extra.txt"), "v1").unwrap();
        std::fs::write(dir.path().join("pipeline.yaml"), pipeline).unwrap();
        Project { dir }
    }

    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    pub fn cmd(&self, args: &[&str]) -> Command {
        let mut c = Command::new(BIN);
        c.current_dir(self.path()).args(args).env("CI", "1").env_remove("FLYPIPE_ENV_FILE");
        c
    }

    pub fn run(&self, args: &[&str]) -> Output {
        self.cmd(args).output().unwrap()
    }

    /// Runs and returns (exit code, stdout + stderr).
    pub fn out(&self, args: &[&str]) -> (i32, String) {
        let o = self.run(args);
        (o.status.code().unwrap_or(-1), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
    }

    pub fn ok(&self, args: &[&str]) -> String {
        let (code, text) = self.out(args);
        assert_eq!(code, 0, "flypipe {args:?} failed:\n{text}");
        text
    }

    /// Instance names a run reports as executed.
    pub fn ran(&self, args: &[&str]) -> Vec<String> {
        ran_in(&self.ok(args))
    }

    pub fn entries(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(self.path().join("cache/entries"))
            .map(|rd| rd.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect())
            .unwrap_or_default();
        v.sort();
        v
    }

    pub fn lock(&self) -> serde_json::Value {
        self.lock_of("pipeline.lock")
    }

    pub fn lock_of(&self, name: &str) -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(self.path().join(name)).unwrap()).unwrap()
    }
}

pub fn ran_in(text: &str) -> Vec<String> {
    let mut v: Vec<String> = text.lines().filter_map(|l| l.strip_prefix("done    ")).map(|l| l.split(" (").next().unwrap().to_string()).collect();
    v.sort();
    v
}

pub fn glob_one(dir: &Path, file: &str) -> Option<PathBuf> {
    std::fs::read_dir(dir).ok()?.flatten().map(|e| e.path().join(file)).find(|p| p.exists())
}

pub fn wait_for<T>(mut f: impl FnMut() -> Option<T>, limit: Duration) -> Option<T> {
    let t = Instant::now();
    while t.elapsed() < limit {
        if let Some(x) = f() {
            return Some(x);
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    None
}

