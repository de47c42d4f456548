//! Starting one stage process: its job file in the environment, stdout and stderr into the
//! entry's log, a working folder of its own, death with the runner, and its wall time and peak
//! RSS from `wait4(2)`.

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
}

impl Outcome {
    /// True when it exited with status 0.
    pub fn success(&self) -> bool {
        self.code == Some(0)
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
    let (code, signal) = if libc::WIFEXITED(status) {
        (Some(libc::WEXITSTATUS(status)), None)
    } else if libc::WIFSIGNALED(status) {
        (None, Some(libc::WTERMSIG(status)))
    } else {
        (None, None)
    };
    // The child is reaped; std's handle must not wait on it again.
    std::mem::forget(child);
    Ok(Outcome { code, signal, wall_s, peak_rss_bytes: usage.ru_maxrss as u64 * 1024 })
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
    }
}
