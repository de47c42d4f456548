//! Starting one stage process: its job file in the environment, stdout and stderr into the
//! entry's log, a working folder of its own, death with the runner, and its wall time, CPU time
//! and peak RSS from `wait4(2)`, with the share of the machine's CPU time the hypervisor stole
//! meanwhile (so a slow run on a shared virtual machine can be told from slow code).

use std::fs::File;
use std::io;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

/// How a stage process ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Exit code, if it exited.
    pub code: Option<i32>,
    /// Signal number, if a signal ended it.
    pub signal: Option<i32>,
    /// Wall time in seconds.
    pub wall_s: f64,
    /// Peak resident set size in bytes.
    pub peak_rss_bytes: u64,
    /// User + system CPU time of the process and its children, in seconds.
    pub cpu_s: f64,
    /// Share of the whole machine's CPU time stolen by the hypervisor during the run, from
    /// `/proc/stat` (`None` where that is unavailable, or the run was shorter than a clock tick).
    pub steal_share: Option<f64>,
}

impl Outcome {
    /// True when it exited with status 0.
    pub fn success(&self) -> bool {
        self.code == Some(0)
    }

    /// What the cache records of a successful run on this machine: started and finished
    /// (seconds since the epoch), the threads granted, and the Slurm job that ran it, if one did.
    pub fn timing(&self, started_unix: f64, finished_unix: f64, threads: usize, slurm_job: Option<String>) -> crate::store::RunTiming {
        let resources = crate::store::Resources { threads, cpu_s: self.cpu_s, steal_share: self.steal_share, host: Some(crate::env_facts::hostname()), slurm_job };
        crate::store::RunTiming { started_unix, finished_unix, wall_s: self.wall_s, peak_rss_bytes: self.peak_rss_bytes, resources }
    }

    /// "exit status 3" / "killed by signal 9".
    pub fn describe(&self) -> String {
        match (self.code, self.signal) {
            (Some(c), _) => format!("exit status {c}"),
            (_, Some(s)) => format!("killed by signal {s}"),
            _ => "ended abnormally".into(),
        }
    }
}

/// Runs `argv` with `FLYPIPE_JOB=job` in `cwd`, appending its output to `log`. `threads` is
/// exported as `FLYPIPE_THREADS` (and the usual thread-pool variables); it never enters a key.
pub fn run_stage(argv: &[String], job: &Path, cwd: &Path, log: &Path, threads: usize) -> io::Result<Outcome> {
    let (prog, args) = argv.split_first().ok_or_else(|| io::Error::other("empty command"))?;
    let log_out = File::options().create(true).append(true).open(log)?;
    let log_err = log_out.try_clone()?;
    let mut cmd = Command::new(prog);
    cmd.args(args)
        .current_dir(cwd)
        .env(flypipe_stage::JOB_ENV, job)
        .env("FLYPIPE_THREADS", threads.to_string())
        .env("RAYON_NUM_THREADS", threads.to_string())
        .env("OMP_NUM_THREADS", threads.to_string())
        .stdin(Stdio::null())
        .stdout(log_out)
        .stderr(log_err);
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            // Die with the runner: a killed run must not leave a stage writing on.
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
    let start = Instant::now();
    let steal0 = steal_ticks();
    let child = cmd.spawn().map_err(|e| io::Error::other(format!("cannot start `{prog}`: {e}")))?;
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: zeroed rusage is a valid value for wait4 to fill in.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    loop {
        // SAFETY: waiting on our own child with valid out-pointers.
        let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
        if r == pid {
            break;
        }
        let e = io::Error::last_os_error();
        if e.raw_os_error() != Some(libc::EINTR) {
            return Err(e);
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    let steal_share = match (steal0, steal_ticks()) {
        (Some((s0, t0)), Some((s1, t1))) if t1 > t0 => Some((s1 - s0) as f64 / (t1 - t0) as f64),
        _ => None,
    };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    let cpu_s = tv(usage.ru_utime) + tv(usage.ru_stime);
    let (code, signal) = if libc::WIFEXITED(status) {
        (Some(libc::WEXITSTATUS(status)), None)
    } else if libc::WIFSIGNALED(status) {
        (None, Some(libc::WTERMSIG(status)))
    } else {
        (None, None)
    };
    // The child is reaped; std's handle must not wait on it again.
    std::mem::forget(child);
    Ok(Outcome { code, signal, wall_s, peak_rss_bytes: usage.ru_maxrss as u64 * 1024, cpu_s, steal_share })
}

/// Whole-machine CPU ticks from `/proc/stat`: (stolen, all states together).
fn steal_ticks() -> Option<(u64, u64)> {
    let s = std::fs::read_to_string("/proc/stat").ok()?;
    let v: Vec<u64> = s.lines().find(|l| l.starts_with("cpu "))?.split_whitespace().skip(1).map(|x| x.parse().ok()).collect::<Option<_>>()?;
    // user nice system idle iowait irq softirq steal (guest time is already in user and nice)
    (v.len() >= 8).then(|| (v[7], v[..8].iter().sum()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn captures_output_status_and_rss() {
        let d = tempfile::tempdir().unwrap();
        let log = d.path().join("log.txt");
        let argv: Vec<String> = ["sh", "-c", "echo out; echo err >&2; echo $FLYPIPE_JOB; exit 3"].iter().map(|s| s.to_string()).collect();
        let o = run_stage(&argv, Path::new("/x/job.json"), d.path(), &log, 1).unwrap();
        assert_eq!(o.code, Some(3));
        assert!(!o.success());
        assert!(o.peak_rss_bytes > 0);
        assert_eq!(std::fs::read_to_string(&log).unwrap(), "out\nerr\n/x/job.json\n");
        let argv: Vec<String> = ["sh", "-c", "kill -9 $$"].iter().map(|s| s.to_string()).collect();
        assert_eq!(run_stage(&argv, Path::new("j"), d.path(), &log, 1).unwrap().signal, Some(9));
        // CPU time is the child's: a fixed amount of work (0.2-0.5 s of CPU; a deadline loop
        // would get little CPU on a loaded machine) counts, a sleep does not.
        let busy: Vec<String> = ["sh", "-c", "i=0; while [ $i -lt 150000 ]; do i=$((i+1)); done"].iter().map(|s| s.to_string()).collect();
        let o = run_stage(&busy, Path::new("j"), d.path(), &log, 1).unwrap();
        assert!(o.cpu_s > 0.1 && o.cpu_s <= o.wall_s + 0.05, "cpu {} wall {}", o.cpu_s, o.wall_s);
        // 0.3 s is some 30 clock ticks per CPU: enough for /proc/stat to give a share.
        assert!(o.steal_share.is_some_and(|s| (0.0..=1.0).contains(&s)), "{:?}", o.steal_share);
        let idle: Vec<String> = ["sleep", "0.3"].iter().map(|s| s.to_string()).collect();
        let o = run_stage(&idle, Path::new("j"), d.path(), &log, 1).unwrap();
        assert!(o.cpu_s < 0.1 && o.wall_s >= 0.3, "cpu {} wall {}", o.cpu_s, o.wall_s);
    }
}
