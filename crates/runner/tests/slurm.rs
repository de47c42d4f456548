//! The slurm executor against a real Slurm cluster (`scripts/slurm-local up` makes a one-node
//! one here): the same cache as the local executor, job arrays, a stage failure, a job cancelled
//! with `scancel` and a requeued job ending in a correct cache, Ctrl-C cancelling the run's
//! jobs, an orphaned job adopted by the next run, two runners sharing one cache.
//!
//! Without a cluster these tests say so and pass, unless `FLYPIPE_SLURM=required` (CI sets it,
//! after bringing the cluster up): then a missing cluster fails them. One test needs no cluster:
//! stand-in Slurm commands show a node failure and a job purged from the listing.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::*;

/// The fixture pipeline with fast polling and small jobs.
fn pipeline(extra_params_a: &str) -> String {
    let executor = "executor:\n  kind: local\n  slurm: {poll_s: 0.2, poll_max_s: 1, latency_wait_s: 10}\n  resources: {cpus: 1, mem: 100M, time: \"10:00\"}\nstages:\n";
    PIPELINE.replacen("stages:\n", executor, 1).replace("sleep: 0", extra_params_a)
}

fn cluster() -> bool {
    let up = Command::new("scontrol").arg("ping").output().is_ok_and(|o| o.status.success() && String::from_utf8_lossy(&o.stdout).contains("UP"));
    if !up {
        assert_ne!(std::env::var("FLYPIPE_SLURM").as_deref(), Ok("required"), "FLYPIPE_SLURM=required but no Slurm cluster answers `scontrol ping`");
        eprintln!("no Slurm cluster answers `scontrol ping`: skipped (scripts/slurm-local up makes one)");
    }
    up
}

/// (key, output hash) of every instance in a project's lock file.
fn results(p: &Project) -> Vec<(String, String, String)> {
    let lock = p.lock();
    let mut v: Vec<(String, String, String)> = lock["instances"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(n, i)| (n.clone(), i["key"].as_str().unwrap().to_string(), i["output_hash"].as_str().unwrap().to_string()))
        .collect();
    v.sort();
    v
}

/// The job id recorded for `instance` in `cache/jobs/`, once there is one.
fn job_of(p: &Project, instance: &str) -> Option<String> {
    let rd = std::fs::read_dir(p.path().join("cache/jobs")).ok()?;
    for e in rd.flatten() {
        if !e.file_name().to_string_lossy().ends_with(".job.json") {
            continue;
        }
        let Ok(bytes) = std::fs::read(e.path()) else { continue };
        let Ok(r) = serde_json::from_slice::<serde_json::Value>(&bytes) else { continue };
        if r["instance"] == instance {
            return r["job"].as_str().map(str::to_string);
        }
    }
    None
}

fn job_state(job: &str) -> String {
    let o = Command::new("squeue").args(["--noheader", "--states=all", "--format=%T", &format!("--jobs={job}")]).output().unwrap();
    String::from_utf8_lossy(&o.stdout).trim().to_string()
}

fn sh(args: &[&str]) {
    let o = Command::new(args[0]).args(&args[1..]).output().unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

/// Waits until `a`'s stage has started on its node (the fixture writes `started` into scratch).
fn wait_started(p: &Project) -> String {
    if wait_for(|| glob_one(&p.path().join("cache/scratch"), "started"), Duration::from_secs(60)).is_none() {
        // Say what holds the node: a queue full of someone else's jobs reads differently from a
        // node that is down.
        let show = |args: &[&str]| Command::new(args[0]).args(&args[1..]).output().map(|o| String::from_utf8_lossy(&o.stdout).into_owned()).unwrap_or_default();
        panic!("stage a did not start under Slurm in 60 s\nsqueue:\n{}sinfo:\n{}", show(&["squeue", "-a"]), show(&["sinfo", "-N", "-l"]));
    }
    wait_for(|| job_of(p, "a"), Duration::from_secs(10)).expect("a's job is recorded")
}

fn no_leftovers(p: &Project) {
    for d in ["cache/jobs", "cache/tmp"] {
        let left: Vec<String> = std::fs::read_dir(p.path().join(d)).map(|rd| rd.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect()).unwrap_or_default();
        assert!(left.is_empty(), "{d} after the run: {left:?}");
    }
}

#[test]
fn slurm_builds_the_same_cache_as_local() {
    if !cluster() {
        return;
    }
    let text = pipeline("sleep: 0");
    let local = Project::new(&text);
    local.ok(&["run", "all"]);
    let remote = Project::new(&text);
    let out = remote.ok(&["run", "all", "--executor", "slurm"]);
    // b's two seeds went as one job array.
    let b: Vec<&str> = out.lines().filter(|l| l.starts_with("submit  b[")).collect();
    assert_eq!(b.len(), 2, "{out}");
    assert!(b.iter().all(|l| l.contains('_')), "not an array: {out}");
    assert_eq!(results(&local), results(&remote), "the executors disagree");
    assert!(remote.ok(&["verify"]).contains("5 ok, 0 corrupt"));
    no_leftovers(&remote);
    // An unchanged rerun submits nothing.
    let again = remote.ok(&["run", "all", "--executor", "slurm"]);
    assert!(again.contains("0 ran, 5 cached") && !again.contains("submit"), "{again}");
    // The executor can come from pipeline.yaml (or a profile, or -S) too.
    std::fs::write(remote.path().join("pipeline.yaml"), text.replace("kind: local", "kind: slurm")).unwrap();
    let forced = remote.ok(&["run", "d", "--force", "d"]);
    assert!(forced.contains("submit  d (Slurm job"), "{forced}");
    assert_eq!(results(&local), results(&remote));
}

#[test]
fn a_failed_stage_is_reported_like_a_local_failure() {
    if !cluster() {
        return;
    }
    let p = Project::new(&pipeline("sleep: 0"));
    let (code, out) = p.out(&["-S", "c.fail=true", "run", "all", "--executor", "slurm"]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("FAILED  c: exit status 3 after "), "{out}");
    assert!(out.contains("| something went wrong in the fixture"), "{out}");
    assert!(std::fs::read_to_string(p.path().join("cache/failed/c/log.txt")).unwrap().contains("something went wrong"));
    assert_eq!(p.entries().len(), 4, "a, b x2, d committed; c not");
    no_leftovers(&p);
}

#[test]
fn a_cancelled_and_a_requeued_job_end_in_a_correct_cache() {
    if !cluster() {
        return;
    }
    let text = pipeline("sleep: 4");
    let reference = Project::new(&text);
    reference.ok(&["run", "all"]);
    // scancel mid-run: the instance fails, its dependents are skipped, nothing half-made stays.
    let p = Project::new(&text);
    let child = p.cmd(&["run", "all", "--executor", "slurm"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let job = wait_started(&p);
    sh(&["scancel", &job]);
    let o = child.wait_with_output().unwrap();
    let out = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(out.contains(&format!("FAILED  a: Slurm job {job} ended CANCELLED")), "{out}");
    assert!(out.contains("skip    c (upstream"), "{out}");
    assert_eq!(p.entries().len(), 1, "only d is in the cache: {out}");
    // The rerun builds the rest, and the cache is the local executor's.
    let again = p.ok(&["run", "all", "--executor", "slurm"]);
    assert!(again.contains("cached  d"), "{again}");
    assert_eq!(results(&reference), results(&p));
    no_leftovers(&p);

    // A requeued job (preemption, an operator's `scontrol requeue`) runs again and completes.
    // Its stage runs longer (12 s), so the requeue lands while it runs even on a loaded
    // machine (with 4 s, a busy CI box once saw the job finish first).
    let text = pipeline("sleep: 12");
    let reference = Project::new(&text);
    reference.ok(&["run", "all"]);
    let q = Project::new(&text);
    let mut child = q.cmd(&["run", "all", "--executor", "slurm"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    // The runner's lines (stderr), read as they come: the requeue waits until the runner has
    // itself seen the job running (a fixed pause once lost that race on a busy cluster, and the
    // runner, never having seen the first run, could not call the second one a requeue).
    let lines = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let reader = {
        let (lines, err) = (lines.clone(), child.stderr.take().unwrap());
        std::thread::spawn(move || {
            use std::io::BufRead;
            for l in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                let mut g = lines.lock().unwrap();
                g.push_str(&l);
                g.push('\n');
            }
        })
    };
    let job = wait_started(&q);
    wait_for(|| lines.lock().unwrap().contains(&format!("run     a (Slurm job {job}")).then_some(()), Duration::from_secs(30)).unwrap_or_else(|| panic!("the runner never reported a running:\n{}", lines.lock().unwrap()));
    sh(&["scontrol", "requeue", &job]);
    wait_for(|| (job_state(&job) == "PENDING").then_some(()), Duration::from_secs(30)).expect("requeued job pending");
    // Slurm holds a requeued job back for two minutes; let it go sooner. Not within the second
    // of the requeue, though: slurmd refuses a launch in the same second the job's credential
    // was revoked ("Job credential revoked").
    std::thread::sleep(Duration::from_millis(1500));
    sh(&["scontrol", "update", &format!("JobId={job}"), "StartTime=now"]);
    let o = child.wait_with_output().unwrap();
    reader.join().unwrap();
    let out = format!("{}{}", String::from_utf8_lossy(&o.stdout), lines.lock().unwrap());
    assert_eq!(o.status.code(), Some(0), "{out}");
    assert!(out.contains(&format!("requeue a (Slurm job {job}")), "{out}");
    let entry_log = std::fs::read_to_string(q.path().join("cache/entries").join(&results(&q).iter().find(|r| r.0 == "a").unwrap().1).join("log.txt")).unwrap();
    assert!(entry_log.contains("restart 0") && entry_log.contains("restart 1"), "{entry_log}");
    assert_eq!(results(&reference), results(&q));
    no_leftovers(&q);
}

#[test]
fn interrupt_cancels_and_an_orphaned_job_is_adopted() {
    if !cluster() {
        return;
    }
    let text = pipeline("sleep: 30");
    // Ctrl-C (SIGINT): the runner cancels its job and leaves.
    let p = Project::new(&text);
    let child = p.cmd(&["run", "a", "--until", "a", "--executor", "slurm"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let job = wait_started(&p);
    // SAFETY: sending a signal to our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let o = child.wait_with_output().unwrap();
    let out = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_ne!(o.status.code(), Some(0), "{out}");
    assert!(out.contains("interrupted"), "{out}");
    let state = wait_for(|| Some(job_state(&job)).filter(|s| !matches!(s.as_str(), "RUNNING" | "COMPLETING")), Duration::from_secs(30)).unwrap();
    assert_eq!(state, "CANCELLED", "job {job} after the interrupt");
    assert!(job_of(&p, "a").is_none(), "the cancelled job's record stayed");

    // A runner killed outright (SIGKILL) cannot cancel: its job goes on. The local executor
    // will not build over it; the next slurm run adopts it.
    let q = Project::new(&pipeline("sleep: 5"));
    let mut child = q.cmd(&["run", "a", "--until", "a", "--executor", "slurm"]).stdout(Stdio::null()).stderr(Stdio::null()).spawn().unwrap();
    let job = wait_started(&q);
    // SAFETY: as above.
    unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    child.wait().unwrap();
    let status = q.ok(&["status"]);
    assert!(status.contains(&format!("stale   a: being built by Slurm job {job} (submitted by pid")), "{status}");
    let (code, out) = q.out(&["run", "a", "--until", "a"]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains(&format!("Slurm job {job} (submitted by pid")) && out.contains("is still building a"), "{out}");
    let gc = q.ok(&["gc"]);
    assert!(!gc.contains("remove tmp"), "gc removed the folder a live job writes: {gc}");
    let out = q.ok(&["run", "a", "--until", "a", "--executor", "slurm"]);
    assert!(out.contains(&format!("adopt   a (Slurm job {job} of pid")), "{out}");
    assert!(out.contains("1 ran"), "{out}");
    no_leftovers(&q);
}

#[test]
fn two_runners_sharing_a_cache_submit_each_instance_once() {
    if !cluster() {
        return;
    }
    let p = Project::new(&pipeline("sleep: 1"));
    let start = || p.cmd(&["run", "all", "--executor", "slurm"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let (x, y) = (start(), start());
    let (x, y) = (x.wait_with_output().unwrap(), y.wait_with_output().unwrap());
    let text = |o: &std::process::Output| format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let (tx, ty) = (text(&x), text(&y));
    assert!(x.status.success() && y.status.success(), "{tx}\n---\n{ty}");
    let submitted = |t: &str| t.lines().filter(|l| l.starts_with("submit  ")).count();
    assert_eq!(submitted(&tx) + submitted(&ty), 5, "each of the 5 instances once:\n{tx}\n---\n{ty}");
    assert!(p.ok(&["verify"]).contains("5 ok, 0 corrupt"));
    no_leftovers(&p);
}


/// A stand-in for Slurm's commands on PATH, for what a one-node cluster cannot show: `sbatch`
/// records its arguments and runs the script in the background (the first submission's node
/// "fails" instead: NODE_FAIL on `node1`); `squeue` lists RUNNING until the script is done,
/// then COMPLETED, except the jobs named in `purged` (gone from the listing, as after
/// MinJobAge); `sacct` says TIMEOUT for those.
fn fake_slurm(dir: &Path, purged: &[&str]) -> std::path::PathBuf {
    let bin = dir.join("fakebin");
    std::fs::create_dir_all(&bin).unwrap();
    let st = dir.join("fakestate");
    std::fs::create_dir_all(&st).unwrap();
    let st = st.display().to_string();
    let write = |name: &str, text: String| {
        let p = bin.join(name);
        std::fs::write(&p, text).unwrap();
        std::fs::set_permissions(&p, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    };
    write(
        "sbatch",
        format!(
            r#"#!/bin/sh
n=$(cat {st}/counter 2>/dev/null || echo 0); n=$((n + 1)); echo $n > {st}/counter
echo "$@" >> {st}/sbatch.log
cat > {st}/script.$n
if [ $n -gt 1 ]; then
  (SLURM_JOB_ID=$n sh {st}/script.$n > /dev/null 2>&1; touch {st}/done.$n) &
fi
echo $n
"#
        ),
    );
    let purged = purged.join(" ");
    write(
        "squeue",
        format!(
            r#"#!/bin/sh
n=$(cat {st}/counter 2>/dev/null || echo 0)
i=1
while [ $i -le $n ]; do
  if [ $i -eq 1 ]; then echo "1|NODE_FAIL|NodeDown|node1|N/A"
  elif [ -e {st}/done.$i ]; then
    case " {purged} " in *" $i "*) ;; *) echo "$i|COMPLETED|None|node2|N/A" ;; esac
  else echo "$i|RUNNING|None|node2|2026-12-17T00:00:0$i"; fi
  i=$((i + 1))
done
"#
        ),
    );
    write("sacct", "#!/bin/sh\necho TIMEOUT\n".to_string());
    write("scancel", "#!/bin/sh\nexit 0\n".to_string());
    bin
}

fn with_path(cmd: &mut Command, bin: &Path) {
    cmd.env("PATH", format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default()));
}

#[test]
fn a_failed_node_is_resubmitted_without_it_and_a_purged_job_is_asked_of_sacct() {
    // No cluster needed: the stand-in commands above.
    let p = Project::new(&pipeline("sleep: 0"));
    let bin = fake_slurm(p.path(), &[]);
    let mut cmd = p.cmd(&["run", "a", "--until", "a", "--executor", "slurm"]);
    with_path(&mut cmd, &bin);
    let o = cmd.output().unwrap();
    let out = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{out}");
    assert!(out.contains("resubmit a (node node1 failed; Slurm job 2, excluding node1)"), "{out}");
    let log = std::fs::read_to_string(p.path().join("fakestate/sbatch.log")).unwrap();
    let calls: Vec<&str> = log.lines().collect();
    assert_eq!(calls.len(), 2, "{log}");
    assert!(!calls[0].contains("--exclude") && calls[1].contains("--exclude=node1"), "{log}");
    assert!(out.contains("Slurm job 2 on "), "{out}");
    no_leftovers(&p);

    // A job gone from squeue's listing without an entry: sacct's state names the failure. Here
    // the stage cannot even start (its spec is gone), so no entry appears.
    let q = Project::new(&pipeline("sleep: 0").replace("latency_wait_s: 10", "latency_wait_s: 1"));
    let bin = fake_slurm(q.path(), &["2"]);
    std::fs::write(bin.join("sbatch"), std::fs::read_to_string(bin.join("sbatch")).unwrap().replace("(SLURM_JOB_ID=$n sh", "(rm -f \"$(grep -o \"/[^']*task.json\" {st}/script.$n)\"; SLURM_JOB_ID=$n sh".replace("{st}", &q.path().join("fakestate").display().to_string()).as_str())).unwrap();
    let mut cmd = q.cmd(&["run", "a", "--until", "a", "--executor", "slurm"]);
    with_path(&mut cmd, &bin);
    let o = cmd.output().unwrap();
    let out = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert_eq!(o.status.code(), Some(1), "{out}");
    assert!(out.contains("FAILED  a: Slurm job 2 ended TIMEOUT"), "{out}");
}
