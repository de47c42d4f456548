//! End-to-end tests of the runner on fixture projects: a temporary folder with a
//! `pipeline.yaml` whose stages run `tests/fixture/stage.py` (it speaks the job protocol).

use std::time::{Duration, Instant};

mod common;
use common::*;

#[test]
fn second_run_executes_nothing() {
    let p = Project::new(PIPELINE);
    assert_eq!(p.ran(&["run", "all"]), ["a", "b[seed=1]", "b[seed=2]", "c", "d"]);
    let lock1 = std::fs::read(p.path().join("pipeline.lock")).unwrap();
    let text = p.ok(&["run", "all"]);
    assert!(ran_in(&text).is_empty(), "{text}");
    assert!(text.contains("0 ran, 5 cached"), "{text}");
    assert_eq!(std::fs::read(p.path().join("pipeline.lock")).unwrap(), lock1, "a no-op run must not rewrite pipeline.lock");
    assert!(p.ok(&["status"]).lines().all(|l| l.starts_with("fresh")));
}

#[test]
fn parameter_change_reruns_the_stage_and_its_dependents_only() {
    let p = Project::new(PIPELINE);
    p.ok(&["run", "all"]);
    // `value` of b changes b's bytes, so c reruns too; a and d stay cached.
    let why = p.ok(&["-S", "b.value=B2", "why", "b"]);
    assert!(why.contains("b[seed=1]: will run because\n  params.value b -> B2"), "{why}");
    let status = p.ok(&["-S", "b.value=B2", "status"]);
    assert!(status.contains("fresh   a") && status.contains("fresh   d"), "{status}");
    assert!(status.contains("stale   c: input b[seed=1] is stale"), "{status}");
    assert_eq!(p.ran(&["-S", "b.value=B2", "run", "all"]), ["b[seed=1]", "b[seed=2]", "c"]);
    // Going back is free: the first configuration's entries are still in the cache.
    let why = p.ok(&["why", "b[seed=2]"]);
    assert!(why.starts_with("b[seed=2]: up to date (key "), "{why}");
    assert!(ran_in(&p.ok(&["run", "all"])).is_empty());
    // After gc (which keeps only what pipeline.lock references) `why` diffs against the last run.
    p.ok(&["gc"]);
    let why = p.ok(&["-S", "b.value=B2", "why", "b[seed=2]"]);
    assert_eq!(why.trim(), "b[seed=2]: will run because\n  params.value b -> B2");
    // A float parameter prints as written.
    let why = p.ok(&["-S", "b.value=B2", "-S", "b.lr=3e-4", "why", "b[seed=1]"]);
    assert!(why.contains("params.lr 1e-4 -> 3e-4"), "{why}");
}

#[test]
fn early_cutoff_keeps_consumers_cached() {
    let p = Project::new(&PIPELINE.replace("constant: false", "constant: true"));
    p.ok(&["run", "all"]);
    // a's parameter changes, a reruns, but its output bytes are identical: b and c stay cached.
    let text = p.ok(&["-S", "a.value=other", "run", "all"]);
    assert_eq!(ran_in(&text), ["a"], "{text}");
    assert!(text.contains("cached  b[seed=1]") && text.contains("cached  c"), "{text}");
}

#[test]
fn code_change_reruns_the_stage() {
    let p = Project::new(PIPELINE);
    p.ok(&["run", "all"]);
    std::fs::write(p.path().join("c_extra.txt"), "v2").unwrap();
    let why = p.ok(&["why", "c"]);
    assert_eq!(why.trim(), "c: will run because\n  code changed (file:c_extra.txt)");
    assert_eq!(p.ran(&["run", "all"]), ["c"]);
    // Editing the shared stage script reruns everything.
    let mut s = std::fs::read_to_string(p.path().join("stage.py")).unwrap();
    s.push_str("\n# edited\n");
    std::fs::write(p.path().join("stage.py"), s).unwrap();
    assert_eq!(p.ran(&["run", "all"]), ["a", "b[seed=1]", "b[seed=2]", "c", "d"]);
}

#[test]
fn selecting_a_stage_runs_it_and_its_dependents() {
    let p = Project::new(PIPELINE);
    p.ok(&["run", "all"]);
    assert_eq!(p.ran(&["run", "b[seed=2]", "--force", "b[seed=2]"]), ["b[seed=2]"]);
    let p = Project::new(PIPELINE);
    // b[seed=1] and what depends on it (c), and what c needs (b[seed=2]); not d.
    assert_eq!(p.ran(&["run", "b[seed=1]", "--until", "b"]), ["a", "b[seed=1]"]);
    assert_eq!(p.ran(&["run", "b[seed=1]"]), ["b[seed=2]", "c"]);
    assert!(p.ran(&["run", "all", "--until", "b"]).is_empty());
    let text = p.ok(&["run", "all", "--dry-run"]);
    assert!(text.contains("would run d") && text.contains("cached  c"), "{text}");
    assert!(p.entries().len() == 4, "a dry run builds nothing");
    let text = p.ok(&["-S", "a.value=x", "run", "all", "--dry-run"]);
    assert!(text.contains("would run a") && text.contains("would run c (after its inputs are rebuilt)"), "{text}");
}

#[test]
fn profiles_change_matrix_and_parameters() {
    let p = Project::new(PIPELINE);
    assert_eq!(p.ran(&["-p", "toy", "run", "all"]), ["a", "b[seed=1]", "c", "d"]);
    // Each profile keeps its own record: the toy run leaves the default profile's alone.
    assert_eq!(p.lock_of("pipeline.toy.lock")["profile"], "toy");
    assert!(!p.path().join("pipeline.lock").exists(), "a toy run wrote the default profile's pipeline.lock");
    p.ok(&["run", "all"]);
    assert_eq!(p.lock()["profile"], "demo");
    assert_eq!(p.lock_of("pipeline.toy.lock")["instances"].as_object().unwrap().len(), 4, "the demo run changed the toy record");
    // gc keeps what either record references: the toy entries stay runnable from the cache.
    p.ok(&["gc"]);
    let again = p.ok(&["-p", "toy", "run", "all"]);
    assert!(again.contains("0 ran, 4 cached"), "{again}");
    let out = std::fs::read_to_string(p.path().join("figures/out.txt")).unwrap();
    assert!(out.contains("toy {}"), "{out}");
}

#[test]
fn failed_stage_leaves_its_log_and_no_entry() {
    let p = Project::new(PIPELINE);
    let (code, text) = p.out(&["-S", "c.fail=true", "run", "all"]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("FAILED  c: exit status 3 after "), "{text}");
    assert!(text.contains("| something went wrong in the fixture"), "{text}");
    assert_eq!(p.entries().len(), 4, "a, b x2, d committed; c not");
    let log = std::fs::read_to_string(p.path().join("cache/failed/c/log.txt")).unwrap();
    assert!(log.contains("something went wrong"));
    assert!(p.lock()["instances"].get("c").is_none());
}

#[test]
fn kill_during_a_stage_leaves_no_entry_and_no_blocking_lock() {
    let p = Project::new(&PIPELINE.replace("sleep: 0", "sleep: 2.5"));
    let mut child = p.cmd(&["run", "a", "--until", "a"]).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().unwrap();
    let started = wait_for(|| glob_one(&p.path().join("cache/scratch"), "started"), Duration::from_secs(20)).expect("stage started");
    let stage_pid: i32 = std::fs::read_to_string(&started).unwrap().trim().parse().unwrap();
    // SAFETY: sending a signal to our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    child.wait().unwrap();
    // The stage dies with the runner (it would otherwise write on).
    assert!(wait_for(|| (unsafe { libc::kill(stage_pid, 0) } != 0).then_some(()), Duration::from_secs(5)).is_some(), "stage outlived the runner");
    assert!(p.entries().is_empty(), "a killed stage left an entry");
    // The next run neither waits on a dead lock nor finds a half-written entry.
    let t = Instant::now();
    let text = p.ok(&["run", "a", "--until", "a"]);
    assert!(!text.contains("wait "), "{text}");
    assert_eq!(ran_in(&text), ["a"]);
    assert!(t.elapsed() < Duration::from_secs(15));
    // The rerun of the instance cleared the temporary folder the killed run left.
    let left: Vec<String> = std::fs::read_dir(p.path().join("cache/tmp")).unwrap().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect();
    assert!(left.is_empty(), "dead temporary folders after the rerun: {left:?}");
    let gc = p.ok(&["gc"]);
    assert!(!gc.contains("remove tmp"), "{gc}");
}

#[test]
fn gc_clears_the_folder_of_a_killed_run_that_was_not_rerun() {
    let p = Project::new(&PIPELINE.replace("sleep: 0", "sleep: 2.5"));
    let mut child = p.cmd(&["run", "a", "--until", "a"]).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().unwrap();
    wait_for(|| glob_one(&p.path().join("cache/scratch"), "started"), Duration::from_secs(20)).expect("stage started");
    // SAFETY: sending a signal to our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    child.wait().unwrap();
    let gc = p.ok(&["gc"]);
    assert!(gc.contains("remove tmp"), "{gc}");
}

#[test]
fn corrupted_cache_file_is_reported_and_never_served() {
    let p = Project::new(PIPELINE);
    p.ok(&["run", "all"]);
    assert!(p.ok(&["verify"]).contains("5 ok, 0 corrupt"));
    let key = p.lock()["instances"]["a"]["key"].as_str().unwrap().to_string();
    let f = p.path().join("cache/entries").join(&key).join("out/out.txt");
    let mut perm = std::fs::metadata(&f).unwrap().permissions();
    std::os::unix::fs::PermissionsExt::set_mode(&mut perm, 0o644);
    std::fs::set_permissions(&f, perm).unwrap();
    // Same size, different bytes.
    let mut bytes = std::fs::read(&f).unwrap();
    bytes[0] ^= 0x20;
    std::fs::write(&f, &bytes).unwrap();
    let (code, text) = p.out(&["verify"]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains(&format!("CORRUPT {key}: a (out.txt: content hash no longer matches the manifest)")), "{text}");
    assert!(text.contains("4 ok, 1 corrupt"));
    // The corrupt entry is gone from the store; the next run rebuilds a (same bytes: early cutoff).
    let text = p.ok(&["run", "all"]);
    assert_eq!(ran_in(&text), ["a"], "{text}");
    assert!(std::fs::read_to_string(&f).unwrap().starts_with("hello"));
}

#[test]
fn corruption_is_caught_at_lookup_too() {
    let p = Project::new(PIPELINE);
    p.ok(&["run", "all"]);
    let key = p.lock()["instances"]["d"]["key"].as_str().unwrap().to_string();
    let f = p.path().join("cache/entries").join(&key).join("out/out.txt");
    std::fs::remove_file(&f).unwrap();
    std::fs::write(&f, "D {}").unwrap(); // same size, other bytes, new mtime
    let text = p.ok(&["run", "all"]);
    assert!(text.contains("corrupt d:"), "{text}");
    assert_eq!(ran_in(&text), ["d"]);
}

#[test]
fn concurrent_runs_make_the_same_cache_as_one() {
    let slow = PIPELINE.replace("sleep: 0", "sleep: 0.5");
    let one = Project::new(&slow);
    one.ok(&["run", "all"]);
    let two = Project::new(&slow);
    let spawn = || two.cmd(&["run", "all", "-j", "2"]).stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped()).spawn().unwrap();
    let (c1, c2) = (spawn(), spawn());
    let (o1, o2) = (c1.wait_with_output().unwrap(), c2.wait_with_output().unwrap());
    assert!(o1.status.success() && o2.status.success(), "{}\n{}", String::from_utf8_lossy(&o1.stderr), String::from_utf8_lossy(&o2.stderr));
    // Each instance was built once, by one of the two.
    let mut ran = ran_in(&String::from_utf8_lossy(&o1.stderr));
    ran.extend(ran_in(&String::from_utf8_lossy(&o2.stderr)));
    ran.sort();
    assert_eq!(ran, ["a", "b[seed=1]", "b[seed=2]", "c", "d"]);
    // Keys do not depend on where the project is: the same entries, with the same bytes.
    assert_eq!(one.entries(), two.entries());
    let hashes = |p: &Project| -> Vec<String> {
        p.entries().iter().map(|k| {
            let m: serde_json::Value = serde_json::from_slice(&std::fs::read(p.path().join("cache/entries").join(k).join("manifest.json")).unwrap()).unwrap();
            m["output_hash"].as_str().unwrap().to_string()
        }).collect()
    };
    assert_eq!(hashes(&one), hashes(&two));
    assert_eq!(one.lock()["instances"], two.lock()["instances"]);
    assert!(two.ok(&["verify"]).contains("5 ok, 0 corrupt"));
}

#[test]
fn gc_drops_unreferenced_entries() {
    let p = Project::new(PIPELINE);
    p.ok(&["run", "all"]);
    p.ok(&["-S", "d.value=D2", "run", "all"]);
    assert_eq!(p.entries().len(), 6);
    let dry = p.ok(&["gc", "--dry-run"]);
    assert!(dry.contains("would remove entry"), "{dry}");
    assert_eq!(p.entries().len(), 6);
    p.ok(&["gc"]);
    assert_eq!(p.entries().len(), 5);
    assert!(p.ok(&["-S", "d.value=D2", "run", "all"]).contains("0 ran, 5 cached"));
}

#[test]
fn publish_and_show() {
    let p = Project::new(PIPELINE);
    p.ok(&["run", "all"]);
    let out = std::fs::read_to_string(p.path().join("figures/out.txt")).unwrap();
    assert!(out.starts_with("c {}\nb {\"seed\": 1}\nhello {}"), "{out}");
    let prov: serde_json::Value = serde_json::from_slice(&std::fs::read(p.path().join("figures/provenance.json")).unwrap()).unwrap();
    assert_eq!(prov["out.txt"]["instance"], "c");
    assert_eq!(prov["out.txt"]["data_source"], "fixture");
    let show = p.ok(&["show", "c"]);
    assert!(show.contains("(fresh, key") && show.contains("out.txt") && show.contains("\"data_source\":\"fixture\""), "{show}");
    let manifest: serde_json::Value = serde_json::from_slice(
        &std::fs::read(p.path().join("cache/entries").join(p.lock()["instances"]["c"]["key"].as_str().unwrap()).join("manifest.json")).unwrap(),
    )
    .unwrap();
    assert!(manifest["peak_rss_bytes"].as_u64().unwrap() > 1_000_000);
    assert!(manifest["wall_s"].as_f64().unwrap() > 0.0);
    assert_eq!(manifest["record"]["params"]["value"], "c");
    // How it ran: the threads the runner granted (all cores for one job), its CPU time.
    let cores = std::thread::available_parallelism().unwrap().get() as u64;
    assert_eq!(manifest["resources"]["threads"].as_u64(), Some(cores), "{manifest}");
    assert!(manifest["resources"]["cpu_s"].as_f64().unwrap() >= 0.0);
    assert!(show.contains(&format!("thread{}, CPU ", if cores == 1 { "" } else { "s" })), "{show}");
    // An entry written before `resources` existed still reads and shows.
    let path = p.path().join("cache/entries").join(p.lock()["instances"]["c"]["key"].as_str().unwrap()).join("manifest.json");
    let mut old = manifest.clone();
    old.as_object_mut().unwrap().remove("resources");
    std::fs::write(&path, serde_json::to_vec_pretty(&old).unwrap()).unwrap();
    let show = p.ok(&["show", "c"]);
    assert!(show.contains("(fresh, key") && show.contains("  ran      ") && !show.contains("CPU "), "{show}");
}

#[test]
fn dag_text_and_dot() {
    let p = Project::new(PIPELINE);
    insta::assert_snapshot!("dag_text", p.ok(&["dag"]));
    insta::assert_snapshot!("dag_dot", p.ok(&["dag", "--dot"]));
}

#[test]
fn bad_pipeline_files_name_line_and_column() {
    let cases: Vec<(&str, String)> = vec![
        ("unknown stage key", PIPELINE.replace("    deps: [a]\n    params: {value: b", "    dpes: [a]\n    params: {value: b")),
        ("wrong type", PIPELINE.replace("deps: [b]", "deps: b")),
        ("unknown dependency", PIPELINE.replace("deps: [b]", "deps: [bb]")),
        ("cycle", PIPELINE.replace("    params: {value: hello", "    deps: [c]\n    params: {value: hello")),
        ("matrix typo in a profile", PIPELINE.replace("b.matrix.seed: [1]", "b.matrix.sed: [1]")),
        ("unknown parameter in a profile", PIPELINE.replace("a.value: toy", "a.valeu: toy")),
        ("profile value of the wrong type", PIPELINE.replace("a.value: toy", "b.lr: fast")),
        ("matrix value missing upstream", PIPELINE.replace("  c:\n", "  e:\n    cmd: [python3, stage.py]\n    code: [stage.py]\n    deps: [b]\n    matrix: {seed: [1, 3]}\n  c:\n")),
        ("cmd without code", PIPELINE.replace("    code: [stage.py]\n    params: {value: d}", "    params: {value: d}")),
        ("yaml syntax", PIPELINE.replace("  d:\n", "  d:\n   x\n")),
    ];
    let mut report = String::new();
    for (what, text) in &cases {
        let p = Project::new(text);
        let (code, out) = p.out(&["-p", "toy", "status"]);
        assert_eq!(code, 2, "{what}: {out}");
        report.push_str(&format!("{what}:\n  {}\n", out.trim()));
    }
    let p = Project::new(PIPELINE);
    for args in [&["-S", "b.lr=fast", "status"][..], &["-S", "b.nope=1", "status"], &["run", "b[sed=1]"], &["-p", "paper", "status"]] {
        let (code, out) = p.out(args);
        assert_eq!(code, 2, "{args:?}: {out}");
        report.push_str(&format!("{}:\n  {}\n", args.join(" "), out.trim()));
    }
    insta::assert_snapshot!("config_errors", report);
}

/// A cargo workspace in miniature: `stage-x` (binary `x`) uses library `liba` and registry crate
/// `serde`; `stage-y` (binary `y`) uses nothing. The "binaries" are scripts running the fixture.
fn mini_workspace() -> Project {
    let p = Project::new("version: 1\nstages:\n  x:\n    bin: x\n    params: {value: x}\n  y:\n    bin: y\n    params: {value: y}\n");
    let w = |rel: &str, text: &str| {
        let f = p.path().join(rel);
        std::fs::create_dir_all(f.parent().unwrap()).unwrap();
        std::fs::write(f, text).unwrap();
    };
    w("Cargo.toml", "[workspace]\nmembers = [\"crates/*\"]\n");
    w("crates/liba/Cargo.toml", "[package]\nname = \"liba\"\n");
    w("crates/liba/src/lib.rs", "pub fn f() {}\n");
    w("crates/liba/tests/t.rs", "#[test] fn t() {}\n");
    w("crates/stagex/Cargo.toml", "[package]\nname = \"stage-x\"\n[[bin]]\nname = \"x\"\npath = \"src/main.rs\"\n");
    w("crates/stagex/src/main.rs", "fn main() { liba::f() }\n");
    // y uses liba in its tests only: liba is not part of y's code.
    w("crates/stagey/Cargo.toml", "[package]\nname = \"stage-y\"\n[[bin]]\nname = \"y\"\npath = \"src/main.rs\"\n[dev-dependencies]\nliba = { path = \"../liba\" }\n");
    w("crates/stagey/src/main.rs", "fn main() {}\n");
    w("Cargo.lock", &lock_text("1.0.0"));
    w("env.json", r#"{"rustc": "1.95.0", "platform": "x86_64-linux"}"#);
    build_bins(&p);
    p
}

fn lock_text(serde: &str) -> String {
    format!(
        "version = 4\n\n[[package]]\nname = \"liba\"\nversion = \"0.1.0\"\n\n[[package]]\nname = \"serde\"\nversion = \"{serde}\"\nsource = \"registry+https://github.com/rust-lang/crates.io-index\"\nchecksum = \"00ff\"\n\n[[package]]\nname = \"stage-x\"\nversion = \"0.1.0\"\ndependencies = [\n \"liba\",\n \"serde\",\n]\n\n[[package]]\nname = \"stage-y\"\nversion = \"0.1.0\"\ndependencies = [\n \"liba\",\n]\n"
    )
}

/// "Builds" the binaries: scripts newer than every source.
fn build_bins(p: &Project) {
    std::thread::sleep(Duration::from_millis(20));
    for b in ["x", "y"] {
        let f = p.path().join("target/release").join(b);
        std::fs::create_dir_all(f.parent().unwrap()).unwrap();
        std::fs::write(&f, "#!/bin/sh\nexec python3 \"$(dirname \"$0\")/../../stage.py\"\n").unwrap();
        let mut perm = std::fs::metadata(&f).unwrap().permissions();
        std::os::unix::fs::PermissionsExt::set_mode(&mut perm, 0o755);
        std::fs::set_permissions(&f, perm).unwrap();
    }
}

#[test]
fn workspace_code_identity_follows_cargo_lock() {
    let p = mini_workspace();
    let env = p.path().join("env.json");
    let run = |args: &[&str]| -> (i32, String) {
        let o = p.cmd(args).env("FLYPIPE_ENV_FILE", &env).output().unwrap();
        (o.status.code().unwrap(), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
    };
    let (code, text) = run(&["run", "all"]);
    assert_eq!((code, ran_in(&text)), (0, vec!["x".to_string(), "y".to_string()]), "{text}");
    // Editing a test of the library changes nothing.
    std::fs::write(p.path().join("crates/liba/tests/t.rs"), "#[test] fn t2() {}\n").unwrap();
    assert!(ran_in(&run(&["run", "all"]).1).is_empty());
    // Editing the library reruns only the stage that links it, once it is rebuilt.
    std::fs::write(p.path().join("crates/liba/src/lib.rs"), "pub fn f() { println!() }\n").unwrap();
    assert_eq!(run(&["why", "x"]).1.trim(), "x: will run because\n  code changed (pkg:liba)");
    let (code, text) = run(&["run", "all"]);
    assert_eq!(code, 1);
    assert!(text.contains("is older than its sources: rebuild"), "{text}");
    build_bins(&p);
    assert_eq!(ran_in(&run(&["run", "all"]).1), ["x"]);
    // Sources outside src/ that a build script compiles count too; benches and examples not.
    std::fs::create_dir_all(p.path().join("crates/liba/csrc")).unwrap();
    std::fs::write(p.path().join("crates/liba/csrc/k.cpp"), "int k() { return 1; }\n").unwrap();
    assert_eq!(run(&["why", "x"]).1.trim(), "x: will run because\n  code changed (pkg:liba)");
    build_bins(&p);
    assert_eq!(ran_in(&run(&["run", "all"]).1), ["x"]);
    for f in ["crates/liba/benches/b.rs", "crates/liba/examples/e.rs"] {
        std::fs::create_dir_all(p.path().join(f).parent().unwrap()).unwrap();
        std::fs::write(p.path().join(f), "fn main() {}\n").unwrap();
    }
    assert!(ran_in(&run(&["run", "all"]).1).is_empty());
    // A dependency upgrade in Cargo.lock.
    std::fs::write(p.path().join("Cargo.lock"), lock_text("1.0.1")).unwrap();
    assert_eq!(run(&["why", "x"]).1.trim(), "x: will run because\n  code changed (registry)");
    assert_eq!(run(&["why", "y"]).1.trim().split(" (key").next().unwrap(), "y: up to date");
    assert_eq!(ran_in(&run(&["run", "all"]).1), ["x"]);
    // A compiler upgrade reruns every compiled stage.
    std::fs::write(&env, r#"{"rustc": "1.96.0", "platform": "x86_64-linux"}"#).unwrap();
    assert!(run(&["why", "y"]).1.contains("env.rustc 1.95.0 -> 1.96.0"));
    assert_eq!(ran_in(&run(&["run", "all"]).1), ["x", "y"]);
    // Missing facts say how to get them.
    std::fs::write(&env, "{}").unwrap();
    let (code, text) = run(&["run", "all"]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("depends on environment fact `platform`") && text.contains("./flypipe setup"), "{text}");
}

#[test]
fn a_stage_with_experiments_reads_their_last_runs() {
    let pipeline = PIPELINE.replace("  d:\n    cmd", "  r:\n    cmd: [python3, stage.py]\n    code: [stage.py]\n    deps: [c]\n    experiments: true\n  d:\n    cmd");
    let p = Project::new(&pipeline);
    std::fs::create_dir(p.path().join("experiments")).unwrap();
    let exp = "question: Does b's value reach c?\nprofile: toy\noverrides:\n  b.value: X\nrun: [b]\nuntil: b\nmetrics: [n_inputs]\n";
    std::fs::write(p.path().join("experiments/x.yaml"), exp).unwrap();
    let r_record = |p: &Project| p.lock()["instances"]["r"]["record"].clone();
    let r_out = |p: &Project| std::fs::read_to_string(p.path().join("cache/entries").join(p.lock()["instances"]["r"]["key"].as_str().unwrap()).join("out/out.txt")).unwrap();
    assert!(p.ran(&["run", "all"]).contains(&"r".to_string()));
    let x = &r_record(&p)["params"]["experiments"][0];
    assert_eq!((x["name"].as_str(), x["profile"].as_str(), x["command"].as_str()), (Some("x"), Some("toy"), Some("./flypipe -e x run")));
    assert_eq!(x["overrides"], serde_json::json!(["b.value: X"]));
    assert_eq!((x["not_run"].clone(), x["found"].clone(), x["lock"].clone()), (serde_json::json!(["b[seed=1]"]), serde_json::json!([]), serde_json::Value::Null));
    // Running the experiment records it in its own lock; the reader reruns with its instance as
    // an input (its bytes reach r), and nothing else reruns.
    assert_eq!(p.ran(&["-e", "x", "run"]), ["a", "b[seed=1]"]);
    assert_eq!(p.ran(&["run", "all"]), ["r"]);
    let rec = r_record(&p);
    assert_eq!(rec["params"]["experiments"][0]["found"], serde_json::json!(["b[seed=1]"]));
    assert_eq!(rec["params"]["experiments"][0]["lock"], "pipeline.toy.x.lock");
    let x_lock = p.lock_of("pipeline.toy.x.lock");
    assert_eq!(rec["inputs"]["experiment:x/b[seed=1]"], x_lock["instances"]["b[seed=1]"]["output_hash"]);
    assert!(r_out(&p).contains("X {\"seed\": 1}"), "{}", r_out(&p));
    assert!(p.ran(&["run", "all"]).is_empty(), "an unchanged project leaves the reader cached");
    assert!(p.ok(&["status"]).lines().all(|l| l.starts_with("fresh")));
    // Its entry evicted: the reader says so (and reruns); editing the question reruns it too.
    std::fs::remove_dir_all(p.path().join("cache/entries").join(x_lock["instances"]["b[seed=1]"]["key"].as_str().unwrap())).unwrap();
    assert_eq!(p.ran(&["run", "all"]), ["r"]);
    assert_eq!(r_record(&p)["params"]["experiments"][0]["missing"], serde_json::json!(["b[seed=1]"]));
    std::fs::write(p.path().join("experiments/x.yaml"), exp.replace("reach c?", "reach r?")).unwrap();
    assert_eq!(p.ran(&["run", "all"]), ["r"]);
    // A broken experiment file stops the reader with its place named, and nothing else.
    std::fs::write(p.path().join("experiments/x.yaml"), "question: q\nrun: [nope]\n").unwrap();
    let (code, text) = p.out(&["run", "all"]);
    assert_ne!(code, 0, "{text}");
    assert!(text.contains("experiments/x.yaml: `run`") && text.contains("unknown stage `nope`"), "{text}");
}

#[test]
fn an_experiment_publishes_beside_the_profiles_outputs() {
    let p = Project::new(PIPELINE);
    p.ok(&["run", "all"]);
    let ours = || std::fs::read_to_string(p.path().join("figures/out.txt")).unwrap();
    let before = ours();
    std::fs::create_dir(p.path().join("experiments")).unwrap();
    std::fs::write(p.path().join("experiments/x.yaml"), "question: q\noverrides:\n  c.value: X\nrun: [c]\n").unwrap();
    let text = p.ok(&["-e", "x", "run"]);
    assert!(text.contains("publish c -> figures/experiments/x/"), "{text}");
    assert_eq!(ours(), before, "the profile's published file is left alone");
    let theirs = std::fs::read_to_string(p.path().join("figures/experiments/x/out.txt")).unwrap();
    assert!(theirs.starts_with("X {}"), "{theirs}");
    // The profile's next run neither removes nor republishes the experiment's files.
    assert!(p.ran(&["run", "all"]).is_empty());
    assert!(p.path().join("figures/experiments/x/out.txt").exists());
}

#[test]
fn status_says_how_much_of_the_record_is_out_of_date() {
    let p = Project::new(PIPELINE);
    p.ok(&["run", "all"]);
    assert!(!p.ok(&["status"]).contains("record  "), "a fresh record is not called out of date");
    std::fs::write(p.path().join("c_extra.txt"), "v2").unwrap();
    let text = p.ok(&["-S", "a.value=other", "status"]);
    assert!(
        text.contains("record  pipeline.lock is out of date: 2 of the 5 instances it records: 1 built by other code than this checkout's (first: c); 1 with other parameters or environment (first: a); `flypipe run all` renews it"),
        "{text}"
    );
    // A stage dropped from the pipeline leaves its record behind until the next run.
    let p2 = Project::new(PIPELINE);
    p2.ok(&["run", "all"]);
    std::fs::write(p2.path().join("pipeline.yaml"), PIPELINE.replace("  d:\n    cmd: [python3, stage.py]\n    code: [stage.py]\n    params: {value: d}\n", "")).unwrap();
    assert!(p2.ok(&["status"]).contains("1 of the 5 instances it records: 1 no longer in the pipeline (first: d)"));
    p2.ok(&["run", "all"]);
    assert!(!p2.ok(&["status"]).contains("record  "), "the run renewed the record");
}
