//! Talking to Slurm by its commands (the `slurm` crates are long abandoned; shelling out is what
//! every workflow engine does): the `sbatch` command line and batch script of a submission,
//! one `squeue` poll for all of this runner's jobs with back-off, `scancel`, what each job state
//! means to the runner, and Ctrl-C / SIGTERM turned into a flag the waiting threads see.

use crate::executor::{JobResources, SlurmSettings};
use anyhow::{anyhow, bail, Context, Result};
use std::collections::{BTreeSet, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// What a job's state means to the runner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Queued, running, requeued, preempted (a preempted job is requeued or cancelled; either
    /// shows up later), suspended: keep waiting.
    Active,
    /// Ended with exit status 0: its entry should be (or soon be) in the cache.
    Completed,
    /// Its node failed: resubmit elsewhere.
    NodeFail,
    /// Ended otherwise (FAILED, CANCELLED, TIMEOUT, OUT_OF_MEMORY, ...).
    Ended,
}

/// The phase of a state as `squeue --format=%T` prints it (`CANCELLED by 0` is CANCELLED).
pub fn phase(state: &str) -> Phase {
    let word = state.split_whitespace().next().unwrap_or("").trim_end_matches('+');
    match word {
        "PENDING" | "CONFIGURING" | "RUNNING" | "COMPLETING" | "SUSPENDED" | "REQUEUED" | "REQUEUE_HOLD" | "REQUEUE_FED" | "RESIZING"
        | "PREEMPTED" | "STOPPED" | "SIGNALING" | "STAGE_OUT" | "RESV_DEL_HOLD" | "POWER_UP_NODE" | "UPDATE_DB" => Phase::Active,
        "COMPLETED" => Phase::Completed,
        "NODE_FAIL" => Phase::NodeFail,
        _ => Phase::Ended,
    }
}

/// One job (or array task) as `squeue` lists it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Row {
    /// `123` or `123_4` (an array task).
    pub id: String,
    /// `PENDING`, `RUNNING`, `COMPLETED`, ...
    pub state: String,
    /// Why it waits or ended (`None`, `Resources`, `BeginTime`, `NonZeroExitCode`, ...).
    pub reason: String,
    /// The node(s) it runs or ran on (empty while pending).
    pub nodes: String,
    /// When it started (or is expected to start); a running job whose start time changed was
    /// requeued and started again in between two polls.
    pub start: String,
}

/// The `--format` the rows are parsed from.
pub const SQUEUE_FORMAT: &str = "%i|%T|%r|%N|%S";

/// Parses `squeue --noheader --format=SQUEUE_FORMAT` output (unparseable lines are skipped).
pub fn parse_squeue(text: &str) -> HashMap<String, Row> {
    text.lines()
        .filter_map(|l| {
            let mut f = l.trim().splitn(5, '|');
            let id = f.next()?.trim();
            let state = f.next()?.trim();
            if id.is_empty() || state.is_empty() {
                return None;
            }
            let reason = f.next().unwrap_or("").trim().to_string();
            let nodes = f.next().unwrap_or("").trim().to_string();
            let start = f.next().unwrap_or("").trim().to_string();
            Some((id.to_string(), Row { id: id.to_string(), state: state.to_string(), reason, nodes, start }))
        })
        .collect()
}

/// The job id from `sbatch --parsable` output (`123` or `123;cluster`).
pub fn parse_parsable(out: &str) -> Result<String> {
    let id = out.trim().split(';').next().unwrap_or("").trim();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        bail!("sbatch printed `{}`, not a job id", out.trim());
    }
    Ok(id.to_string())
}

/// The ids of a submission's tasks: `[ID]` for one instance, `ID_0 .. ID_{n-1}` for an array.
pub fn task_ids(job: &str, n: usize, array: bool) -> Vec<String> {
    if array {
        (0..n).map(|k| format!("{job}_{k}")).collect()
    } else {
        vec![job.to_string()]
    }
}

/// `sbatch` arguments for a submission of `n` instances of one stage (an array when `array`).
/// Logs of Slurm itself (the batch script's own output) go to `log_dir`; each instance's stage
/// log is its entry's `log.txt`.
pub fn sbatch_args(res: &JobResources, name: &str, log_dir: &Path, n: usize, array: bool, exclude: &[String]) -> Vec<String> {
    let pattern = if array { "%A_%a.out" } else { "%j.out" };
    let mut a = vec![
        "--parsable".to_string(),
        format!("--job-name={name}"),
        format!("--output={}", log_dir.join(pattern).display()),
        "--open-mode=append".into(),
        // The stages resume from their scratch state: a preempted or failed node's job may rerun.
        "--requeue".into(),
        format!("--cpus-per-task={}", res.cpus),
    ];
    if let Some(m) = &res.mem {
        a.push(format!("--mem={m}"));
    }
    if res.gpus > 0 {
        a.push(format!("--gres=gpu:{}", res.gpus));
    }
    if let Some(t) = &res.time {
        a.push(format!("--time={t}"));
    }
    if let Some(p) = &res.partition {
        a.push(format!("--partition={p}"));
    }
    if !exclude.is_empty() {
        a.push(format!("--exclude={}", exclude.join(",")));
    }
    if array {
        a.push(format!("--array=0-{}", n - 1));
    }
    a.extend(res.extra.iter().cloned());
    a
}

/// Quotes a string for `sh`.
pub fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The batch script (given to `sbatch` on its standard input): array task K runs
/// `flypipe task SPEC_K`; a single job runs its one spec.
pub fn batch_script(runner: &Path, specs: &[PathBuf]) -> String {
    let mut s = String::from("#!/bin/sh\n# Submitted by flypipe: each task builds one instance into the shared cache.\n");
    s.push_str("case \"${SLURM_ARRAY_TASK_ID:-0}\" in\n");
    for (k, spec) in specs.iter().enumerate() {
        s.push_str(&format!("  {k}) spec={} ;;\n", sh_quote(&spec.display().to_string())));
    }
    s.push_str("  *) echo \"flypipe: this submission has no task ${SLURM_ARRAY_TASK_ID}\" >&2; exit 2 ;;\nesac\n");
    s.push_str(&format!("exec {} task \"$spec\"\n", sh_quote(&runner.display().to_string())));
    s
}

/// Whether job `id` is still in one of Slurm's active states (false where `squeue` is missing,
/// fails, or no longer lists it).
pub fn job_active(id: &str) -> bool {
    let args: Vec<String> = ["--noheader", "--states=all", "--format=%T", &format!("--jobs={id}")].iter().map(|s| s.to_string()).collect();
    run_cmd("squeue", &args, None).is_ok_and(|out| out.lines().any(|l| phase(l.trim()) == Phase::Active))
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    if INTERRUPTED.swap(true, Ordering::SeqCst) {
        // A second Ctrl-C: leave now.
        // SAFETY: _exit is async-signal-safe.
        unsafe { libc::_exit(130) };
    }
}

/// Turns SIGINT, SIGTERM and SIGHUP into [`interrupted`] (a second one exits at once), so the
/// runner can cancel its jobs before it leaves.
pub fn install_interrupt_handler() {
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: installing a handler that only touches an atomic (and may call _exit).
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as *const () as usize;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

/// Whether a SIGINT, SIGTERM or SIGHUP arrived since [`install_interrupt_handler`].
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

/// One `squeue` listing and when it was taken.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// When the listing was taken.
    pub taken: Instant,
    /// Job id -> row.
    pub rows: Arc<HashMap<String, Row>>,
}

struct Poller {
    last: Option<Snapshot>,
    interval: f64,
    failures: u32,
    last_error: String,
}

/// A connection to the cluster, shared by the runner's waiting threads.
pub struct Slurm {
    /// Polling and waiting settings.
    pub settings: SlurmSettings,
    poller: Mutex<Poller>,
    live: Mutex<BTreeSet<String>>,
    /// Set once `sacct` failed: the cluster keeps no accounting (many do not).
    no_accounting: AtomicBool,
}

fn run_cmd(prog: &str, args: &[String], stdin: Option<&str>) -> Result<String> {
    let mut cmd = Command::new(prog);
    cmd.args(args).stdout(Stdio::piped()).stderr(Stdio::piped()).stdin(if stdin.is_some() { Stdio::piped() } else { Stdio::null() });
    let mut child = cmd.spawn().map_err(|e| anyhow!("cannot start `{prog}`: {e} (is Slurm's client installed and on PATH?)"))?;
    if let Some(text) = stdin {
        child.stdin.take().expect("piped").write_all(text.as_bytes())?;
    }
    let o = child.wait_with_output()?;
    if !o.status.success() {
        bail!("`{prog} {}` failed ({}): {}", args.join(" "), o.status, String::from_utf8_lossy(&o.stderr).trim());
    }
    Ok(String::from_utf8_lossy(&o.stdout).into_owned())
}

impl Slurm {
    /// Checks that the cluster answers (`squeue` runs) and returns a connection.
    pub fn connect(settings: SlurmSettings) -> Result<Slurm> {
        let s = Slurm {
            poller: Mutex::new(Poller { last: None, interval: settings.poll_s, failures: 0, last_error: String::new() }),
            settings,
            live: Mutex::new(BTreeSet::new()),
            no_accounting: AtomicBool::new(false),
        };
        s.list().context("the slurm executor needs a cluster that answers `squeue`")?;
        Ok(s)
    }

    fn list(&self) -> Result<HashMap<String, Row>> {
        let args: Vec<String> = ["--noheader", "--me", "--array", "--states=all", &format!("--format={SQUEUE_FORMAT}")].iter().map(|s| s.to_string()).collect();
        Ok(parse_squeue(&run_cmd("squeue", &args, None)?))
    }

    /// Submits `script` with `args`; returns the job id. The task ids it makes (see
    /// [`task_ids`]) are this runner's until [`Slurm::forget`]: an interrupt cancels them.
    pub fn submit(&self, args: &[String], script: &str, n: usize, array: bool) -> Result<Vec<String>> {
        let out = run_cmd("sbatch", args, Some(script))?;
        let ids = task_ids(&parse_parsable(&out)?, n, array);
        self.live.lock().expect("lock").extend(ids.iter().cloned());
        Ok(ids)
    }

    /// Marks a job id as this runner's (an adopted job).
    pub fn track(&self, id: &str) {
        self.live.lock().expect("lock").insert(id.to_string());
    }

    /// The job is resolved: it no longer needs cancelling on interrupt.
    pub fn forget(&self, id: &str) {
        self.live.lock().expect("lock").remove(id);
    }

    /// Cancels every job of this runner that is not resolved; returns their ids.
    pub fn cancel_all(&self) -> Vec<String> {
        let ids: Vec<String> = std::mem::take(&mut *self.live.lock().expect("lock")).into_iter().collect();
        if !ids.is_empty() {
            let _ = run_cmd("scancel", &ids, None);
        }
        ids
    }

    /// The final state of a job that has left `squeue`'s listing, from `sacct` where the cluster
    /// keeps accounting; `None` where it keeps none (then the shared filesystem tells).
    pub fn accounting_state(&self, id: &str) -> Option<String> {
        if self.no_accounting.load(Ordering::Relaxed) {
            return None;
        }
        let args: Vec<String> = ["--noheader", "--parsable2", "--allocations", "--format=State", &format!("--jobs={id}")].iter().map(|s| s.to_string()).collect();
        match run_cmd("sacct", &args, None) {
            Ok(out) => out.lines().map(str::trim).find(|l| !l.is_empty()).map(str::to_string),
            Err(_) => {
                self.no_accounting.store(true, Ordering::Relaxed);
                None
            }
        }
    }

    /// How long to sleep before the next look at the queue.
    pub fn interval(&self) -> Duration {
        Duration::from_secs_f64(self.poller.lock().expect("lock").interval.min(self.settings.poll_max_s))
    }

    /// The latest listing, polling `squeue` when the last one is older than the current interval.
    /// `Ok(None)`: `squeue` failed this time (retried later with back-off); an error once it
    /// failed more than `squeue_retries` times in a row.
    pub fn poll(&self) -> Result<Option<Snapshot>> {
        let mut p = self.poller.lock().expect("lock");
        if let Some(s) = &p.last {
            if s.taken.elapsed().as_secs_f64() < p.interval {
                return Ok(Some(s.clone()));
            }
        }
        let taken = Instant::now();
        match self.list() {
            Ok(rows) => {
                let changed = p.last.as_ref().is_none_or(|old| {
                    let live = self.live.lock().expect("lock");
                    live.iter().any(|id| old.rows.get(id).map(|r| &r.state) != rows.get(id).map(|r| &r.state))
                });
                p.interval = if changed { self.settings.poll_s } else { (p.interval * 1.5).min(self.settings.poll_max_s) };
                p.failures = 0;
                let snap = Snapshot { taken, rows: Arc::new(rows) };
                p.last = Some(snap.clone());
                Ok(Some(snap))
            }
            Err(e) => {
                p.failures += 1;
                p.last_error = format!("{e:#}");
                p.interval = (p.interval * 2.0).min(self.settings.poll_max_s);
                if p.failures > self.settings.squeue_retries {
                    bail!("squeue failed {} times in a row; last: {}", p.failures, p.last_error);
                }
                Ok(None)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_and_rows() {
        for (s, p) in [
            ("PENDING", Phase::Active),
            ("REQUEUED", Phase::Active),
            ("PREEMPTED", Phase::Active),
            ("COMPLETING", Phase::Active),
            ("COMPLETED", Phase::Completed),
            ("NODE_FAIL", Phase::NodeFail),
            ("CANCELLED by 0", Phase::Ended),
            ("CANCELLED+", Phase::Ended),
            ("TIMEOUT", Phase::Ended),
            ("OUT_OF_MEMORY", Phase::Ended),
            ("FAILED", Phase::Ended),
        ] {
            assert_eq!(phase(s), p, "{s}");
        }
        let rows = parse_squeue("12|COMPLETED|None|vm|2026-12-17T21:33:44\n13_0|RUNNING|None|node[1-2]|N/A\n13_1|PENDING|Resources|\n\ngarbage\n");
        assert_eq!(rows.len(), 3);
        assert_eq!(rows["13_0"].nodes, "node[1-2]");
        assert_eq!(rows["13_1"], Row { id: "13_1".into(), state: "PENDING".into(), reason: "Resources".into(), nodes: String::new(), start: String::new() });
        assert_eq!(rows["12"].start, "2026-12-17T21:33:44");
        assert_eq!(parse_parsable("4711\n").unwrap(), "4711");
        assert_eq!(parse_parsable("4711;cluster2").unwrap(), "4711");
        assert!(parse_parsable("sbatch: error: Batch job submission failed").is_err());
        assert_eq!(task_ids("9", 3, true), ["9_0", "9_1", "9_2"]);
        assert_eq!(task_ids("9", 1, false), ["9"]);
    }

    #[test]
    fn submission_command_line_and_script() {
        let res = JobResources { cpus: 2, mem: Some("6G".into()), gpus: 1, time: Some("2:00:00".into()), partition: Some("gpu".into()), extra: vec!["--account=lab".into()] };
        let a = sbatch_args(&res, "flypipe:il", Path::new("/c/slurm"), 4, true, &["n3".into()]);
        assert_eq!(
            a,
            [
                "--parsable",
                "--job-name=flypipe:il",
                "--output=/c/slurm/%A_%a.out",
                "--open-mode=append",
                "--requeue",
                "--cpus-per-task=2",
                "--mem=6G",
                "--gres=gpu:1",
                "--time=2:00:00",
                "--partition=gpu",
                "--exclude=n3",
                "--array=0-3",
                "--account=lab"
            ]
        );
        let one = sbatch_args(&JobResources::default(), "x", Path::new("/c"), 1, false, &[]);
        assert_eq!(one, ["--parsable", "--job-name=x", "--output=/c/%j.out", "--open-mode=append", "--requeue", "--cpus-per-task=1"]);
        let s = batch_script(Path::new("/p/target/release/flypipe"), &[PathBuf::from("/c/jobs/a.task.json"), PathBuf::from("/c/it's.json")]);
        assert!(s.contains("  0) spec='/c/jobs/a.task.json' ;;\n  1) spec='/c/it'\\''s.json' ;;\n"), "{s}");
        assert!(s.ends_with("exec '/p/target/release/flypipe' task \"$spec\"\n"), "{s}");
        // The script runs: task 1 of the array picks the second spec.
        let o = Command::new("sh").arg("-c").arg(s.replace("exec '/p/target/release/flypipe' task", "echo")).env("SLURM_ARRAY_TASK_ID", "1").output().unwrap();
        assert_eq!(String::from_utf8_lossy(&o.stdout), "/c/it's.json\n");
        let o = Command::new("sh").arg("-c").arg(&s).env("SLURM_ARRAY_TASK_ID", "5").output().unwrap();
        assert_eq!(o.status.code(), Some(2));
    }
}
