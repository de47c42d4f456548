//! Faults on the toy study, compared with the clean run of [`crate::clean_study`]:
//! - every stage process killed (SIGKILL) at a seeded random point of its run, and the runner
//!   itself killed mid-run: the reruns end with the clean run's output hashes, no stage outlives
//!   its runner, and nothing is left in `cache/tmp` or `cache/scratch`;
//! - one byte flipped in a cached file of every output kind, silently (size and time kept) and
//!   visibly: `verify` or `status` names the entry, it is quarantined, never served, and the next
//!   run rebuilds exactly that instance;
//! - a cache on a full file system: the failing instance's error says so, no entry or temporary
//!   folder is left, and a rerun with space succeeds with the clean run's bytes.

use crate::clean_study;
use flypipe_e2e::{ran, Project};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::ffi::OsStr;
use std::os::unix::ffi::OsStrExt;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

extern "C" {
    fn kill(pid: i32, sig: i32) -> i32;
}
const SIGKILL: i32 = 9;

/// splitmix64: the seeded draws of kill points and flipped bytes.
struct Draw(u64);
impl Draw {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Live (not zombie) processes working for a job of `project`: (pid, instance). A stage is known
/// by its `FLYPIPE_JOB` (the job file, relative to its working folder, the project).
fn stage_processes(project: &Path) -> Vec<(i32, String)> {
    let project = project.canonicalize().unwrap();
    let mut out = Vec::new();
    let Ok(rd) = std::fs::read_dir("/proc") else { return out };
    for e in rd.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else { continue };
        if stat.rsplit(')').next().is_some_and(|r| r.trim_start().starts_with('Z')) {
            continue;
        }
        let Ok(env) = std::fs::read(e.path().join("environ")) else { continue };
        let Some(job) = env.split(|b| *b == 0).find_map(|v| v.strip_prefix(b"FLYPIPE_JOB=")) else { continue };
        let Ok(cwd) = std::fs::read_link(e.path().join("cwd")) else { continue };
        let job = cwd.join(OsStr::from_bytes(job));
        if !job.starts_with(&project) {
            continue;
        }
        let instance = std::fs::read(&job)
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|j| j["instance"].as_str().map(String::from));
        if let Some(instance) = instance {
            out.push((pid, instance));
        }
    }
    out
}

/// The clean run's output hash per instance (the report's bytes hold its wall times: compared
/// without them, by [`same_report`]).
fn hashes(p: &Project) -> BTreeMap<String, String> {
    p.lock()["instances"].as_object().unwrap().iter().map(|(k, v)| (k.clone(), v["output_hash"].as_str().unwrap().to_string())).collect()
}

fn assert_same_study(p: &Project, what: &str) {
    let (clean, got) = (hashes(clean_study()), hashes(p));
    assert_eq!(clean.keys().collect::<Vec<_>>(), got.keys().collect::<Vec<_>>(), "{what}: other instances");
    for (name, h) in &clean {
        if name != "report" {
            assert_eq!(&got[name], h, "{what}: {name} differs from the clean run");
        }
    }
    for file in ["report.md", "report.html"] {
        let text = |q: &Project| flypipe_report::markdown::without_timing(&std::fs::read_to_string(q.path().join("report").join(file)).unwrap());
        assert_eq!(text(clean_study()), text(p), "{what}: {file} differs beyond its timings");
    }
}

fn empty_or_absent(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir).map(|rd| rd.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect()).unwrap_or_default()
}

#[test]
fn killed_stages_and_a_killed_runner_resume_to_the_clean_bytes() {
    let clean = clean_study();
    let start = Instant::now();
    let mut draw = Draw(39);
    // Each instance's kill point: a uniform fraction of its clean wall time.
    let walls: BTreeMap<String, f64> = clean.lock()["instances"].as_object().unwrap().keys().map(|k| (k.clone(), clean.manifest(k)["wall_s"].as_f64().unwrap())).collect();
    let plan: BTreeMap<String, f64> = walls.iter().map(|(k, w)| (k.clone(), draw.unit() * w)).collect();
    let p = Project::new();
    let mut attempted: BTreeSet<String> = BTreeSet::new();
    let mut killed: Vec<(String, f64, f64)> = Vec::new();
    let mut runner_killed = false;
    let mut runs = 0;
    loop {
        runs += 1;
        assert!(runs <= 80, "the study did not complete after {runs} runs; killed so far: {killed:?}");
        let log = p.path().join(format!("run{runs}.log"));
        let out = std::fs::File::create(&log).unwrap();
        let mut child = p.command(&["-p", "toy", "run", "all", "-j", "2", "--plain"]).stdout(out.try_clone().unwrap()).stderr(out).spawn().unwrap();
        let mut seen: HashMap<i32, Instant> = HashMap::new();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            for (pid, inst) in stage_processes(p.path()) {
                let t0 = *seen.entry(pid).or_insert_with(Instant::now);
                let t = t0.elapsed().as_secs_f64();
                // The runner itself, once, 1 s into the first IL instance.
                if !runner_killed && inst.starts_with("il[") && t > 1.0 {
                    child.kill().unwrap();
                    child.wait().unwrap();
                    runner_killed = true;
                    let gone = (0..100).any(|_| {
                        std::thread::sleep(Duration::from_millis(50));
                        stage_processes(p.path()).is_empty()
                    });
                    assert!(gone, "stage processes outlived their killed runner: {:?}", stage_processes(p.path()));
                    break;
                }
                if !attempted.contains(&inst) && t >= plan[&inst] {
                    // SAFETY: signalling a process by its id.
                    unsafe { kill(pid, SIGKILL) };
                    attempted.insert(inst.clone());
                    killed.push((inst.clone(), t, walls[&inst]));
                }
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let text = std::fs::read_to_string(&log).unwrap();
        if status.success() && text.contains(" 0 failed, 0 skipped") {
            break;
        }
    }
    let finished_first = walls.keys().filter(|k| !attempted.contains(*k)).count();
    eprintln!(
        "kill test: {} of {} instances killed at a seeded point (mean {:.0}% of their clean wall time), {finished_first} finished before theirs, the runner killed once; {runs} runs, {:.0} s",
        killed.len(),
        walls.len(),
        100.0 * killed.iter().map(|(_, t, w)| if *w > 0.0 { (t / w).min(1.0) } else { 0.0 }).sum::<f64>() / killed.len().max(1) as f64,
        start.elapsed().as_secs_f64()
    );
    assert!(runner_killed, "no IL instance ran long enough to kill the runner in it");
    assert!(killed.len() * 2 >= walls.len(), "only {} of {} instances were killed", killed.len(), walls.len());
    assert!(killed.iter().any(|(i, _, _)| i.starts_with("il[")) && killed.iter().any(|(i, _, _)| i.starts_with("ppo[")), "{killed:?}");
    assert_same_study(&p, "after the kills");
    let cache = p.path().join("cache");
    assert_eq!(empty_or_absent(&cache.join("tmp")), Vec::<String>::new(), "temporary folders left");
    assert_eq!(empty_or_absent(&cache.join("scratch")), Vec::<String>::new(), "scratch folders left after the instances completed");
    assert!(p.ok(&["verify"]).contains(" 0 corrupt"));
}

/// A project holding a copy of the clean study's cache (times kept) and lock.
fn copy_of_clean_study() -> Project {
    let p = Project::new();
    let clean = clean_study();
    std::fs::create_dir_all(p.path().join("cache")).unwrap();
    let ok = Command::new("cp").arg("-a").arg(clean.path().join("cache/entries")).arg(p.path().join("cache/")).status().unwrap().success();
    assert!(ok, "cp -a cache/entries");
    std::fs::copy(clean.path().join("pipeline.toy.lock"), p.path().join("pipeline.toy.lock")).unwrap();
    p
}

/// Flips one byte of `file` at a drawn offset; with `keep_time`, size and modification time
/// stay as they were (silent bit rot).
fn flip_byte(file: &Path, draw: &mut Draw, keep_time: bool) {
    use std::os::unix::fs::PermissionsExt;
    let meta = std::fs::metadata(file).unwrap();
    let mode = meta.permissions().mode();
    std::fs::set_permissions(file, std::fs::Permissions::from_mode(mode | 0o200)).unwrap();
    let mut bytes = std::fs::read(file).unwrap();
    assert!(!bytes.is_empty(), "{}", file.display());
    let at = (draw.next() % bytes.len() as u64) as usize;
    bytes[at] ^= 0x01 << (draw.next() % 8);
    std::fs::write(file, &bytes).unwrap();
    if keep_time {
        std::fs::File::options().write(true).open(file).unwrap().set_modified(meta.modified().unwrap()).unwrap();
    }
    std::fs::set_permissions(file, std::fs::Permissions::from_mode(mode)).unwrap();
}

#[test]
fn a_flipped_byte_in_every_output_kind_is_named_quarantined_and_rebuilt_alone() {
    let p = copy_of_clean_study();
    let start = Instant::now();
    assert!(p.ok(&["-p", "toy", "status"]).lines().all(|l| l.starts_with("fresh")), "the copy is fresh");
    // Every kind of output file the study writes, each in the quickest instance that holds one.
    let mut by_kind: BTreeMap<String, (f64, String, Vec<String>)> = BTreeMap::new();
    for name in p.lock()["instances"].as_object().unwrap().keys() {
        let m = p.manifest(name);
        let wall = m["wall_s"].as_f64().unwrap();
        for f in m["files"].as_array().unwrap() {
            let path = f["path"].as_str().unwrap().to_string();
            let kind = path.rsplit('.').next().unwrap().to_string();
            let slot = by_kind.entry(kind).or_insert((f64::INFINITY, String::new(), Vec::new()));
            if wall < slot.0 {
                *slot = (wall, name.clone(), Vec::new());
            }
            if &slot.1 == name {
                slot.2.push(path);
            }
        }
    }
    for kind in ["parquet", "safetensors", "json", "png", "svg", "html", "md", "tex"] {
        assert!(by_kind.contains_key(kind), "the toy study writes no .{kind} (kinds: {:?})", by_kind.keys().collect::<Vec<_>>());
    }
    let mut draw = Draw(3900);
    let mut flipped = 0;
    for (kind, (_, instance, files)) in &by_kind {
        for keep_time in [true, false] {
            let file = &files[(draw.next() % files.len() as u64) as usize];
            let key = p.lock()["instances"][instance]["key"].as_str().unwrap().to_string();
            flip_byte(&p.entry(&key).join("out").join(file), &mut draw, keep_time);
            flipped += 1;
            let line = |text: &str| text.lines().find(|l| l.starts_with(&format!("stale   {instance}:"))).map(String::from);
            if keep_time {
                // Size and time match the manifest: only a full rehash sees it.
                let (code, text) = p.flypipe(&["verify"]);
                assert_ne!(code, 0, "verify must fail on a corrupt entry:\n{text}");
                assert!(text.contains(&format!("CORRUPT {key}: {instance} ({file}: content hash no longer matches the manifest)")), ".{kind}: {text}");
                let status = p.ok(&["-p", "toy", "status"]);
                let l = line(&status).unwrap_or_else(|| panic!(".{kind}: status does not name {instance}:\n{status}"));
                assert!(l.contains("cache entry was corrupt and is in quarantine"), ".{kind}: {l}");
            } else {
                let status = p.ok(&["-p", "toy", "status"]);
                let l = line(&status).unwrap_or_else(|| panic!(".{kind}: status does not name {instance}:\n{status}"));
                assert!(l.contains(&format!("cache entry was corrupt ({file}: content hash no longer matches the manifest)")), ".{kind}: {l}");
            }
            assert!(p.path().join("cache/quarantine").read_dir().unwrap().flatten().any(|e| e.file_name().to_string_lossy().starts_with(&key)), ".{kind}: not quarantined");
            assert!(!p.entry(&key).exists(), ".{kind}: the corrupt entry is still served from cache/entries");
            let text = p.ok(&["-p", "toy", "run", "all", "--plain"]);
            assert_eq!(ran(&text), [instance.clone()], ".{kind}: the rerun must rebuild {instance} alone:\n{text}");
        }
    }
    eprintln!("corrupt-bytes test: {flipped} bytes flipped in {} output kinds ({:?}), {:.0} s", by_kind.len(), by_kind.keys().collect::<Vec<_>>(), start.elapsed().as_secs_f64());
    assert_same_study(&p, "after the rebuilds");
    assert!(p.ok(&["verify"]).contains(" 0 corrupt"));
}

/// Runs `script` in a new user and mount namespace (no privileges needed where user namespaces
/// are allowed), where it may mount a small tmpfs; `None` where the machine refuses namespaces.
fn in_mount_namespace(script: &str, cwd: &Path) -> Option<std::process::Output> {
    let probe = Command::new("unshare").args(["--user", "--map-root-user", "--mount", "true"]).status();
    if !probe.is_ok_and(|s| s.success()) {
        return None;
    }
    Some(Command::new("unshare").args(["--user", "--map-root-user", "--mount", "bash", "-euo", "pipefail", "-c", script]).current_dir(cwd).output().unwrap())
}

#[test]
fn a_full_disk_fails_clearly_leaves_no_entry_and_a_rerun_with_space_succeeds() {
    let clean = clean_study();
    let p = Project::new();
    // `--until rollouts` runs calibrate (24 KB of outputs), which fits, and the rollouts (a 1.5 MB
    // dataset), which does not.
    let runner = flypipe_e2e::repo().join("target/release/flypipe");
    let state = p.path().join("state");
    let script = format!(
        r#"
mkdir -p cache {state}
mount -t tmpfs -o size=1536k tmpfs cache
set +e
CI=1 {runner} -p toy run all --until rollouts --plain > {state}/full.log 2>&1
echo $? > {state}/full.code
set -e
(cd cache && find . -mindepth 1 | sort) > {state}/full.tree
mount -o remount,size=512m cache
CI=1 {runner} -p toy run all --until rollouts --plain > {state}/room.log 2>&1
(cd cache && find . -mindepth 1 | sort) > {state}/room.tree
cp -a cache/entries {state}/entries
"#,
        state = state.display(),
        runner = runner.display()
    );
    let Some(o) = in_mount_namespace(&script, p.path()) else {
        assert_ne!(std::env::var("FLYPIPE_SLURM").as_deref(), Ok("required"), "CI: this machine refuses user and mount namespaces, so the full-disk test cannot run");
        eprintln!("no user namespaces here: the full-disk test is skipped");
        return;
    };
    let read = |f: &str| std::fs::read_to_string(state.join(f)).unwrap_or_default();
    assert!(o.status.success(), "{}\n{}\nfull run:\n{}\nrun with room:\n{}", String::from_utf8_lossy(&o.stderr), String::from_utf8_lossy(&o.stdout), read("full.log"), read("room.log"));
    let full = read("full.log");
    assert_eq!(read("full.code").trim(), "1", "{full}");
    assert!(full.contains("No space left on device"), "the error must say the disk is full:\n{full}");
    assert!(full.lines().any(|l| l.starts_with("FAILED  ")), "{full}");
    // Entries of the instances that completed, and nothing that looks like one for the rest.
    let failed: Vec<&str> = full.lines().filter_map(|l| l.strip_prefix("FAILED  ")).map(|l| l.split(':').next().unwrap()).collect();
    let tree = read("full.tree");
    assert!(!tree.lines().any(|l| l.starts_with("./tmp/")), "temporary folders left on the full disk:\n{tree}");
    for l in tree.lines().filter(|l| l.starts_with("./entries/") && l.matches('/').count() == 2) {
        let key = &l["./entries/".len()..];
        assert!(tree.contains(&format!("./entries/{key}/manifest.json")), "entry {key} has no manifest:\n{tree}");
    }
    let room = read("room.log");
    assert!(room.contains(" 0 failed, 0 skipped"), "{room}");
    for f in &failed {
        assert!(ran(&room).iter().any(|r| r == f), "{f} did not rerun:\n{room}");
    }
    // The instances the full disk stopped come out with the clean run's bytes.
    let clean_hashes = hashes(clean);
    let got = hashes(&p);
    for name in ["calibrate", "rollouts"] {
        assert_eq!(got[name], clean_hashes[name], "{name} after the full disk");
    }
    assert!(!read("room.tree").lines().any(|l| l.starts_with("./tmp/") || l.starts_with("./scratch/")), "{}", read("room.tree"));
    eprintln!("full-disk test: on a 1.5 MiB cache {failed:?} failed with ENOSPC, no entry or temporary folder left; rerun with room: the clean run's bytes");
}
