//! Per-instance locks: `flock(2)` on a file under `cache/locks/`. The kernel drops the lock when
//! its holder dies, however it dies, so a lock left by a killed process is never "stale": the
//! next run simply gets it. The holder's pid and host are written into the file for messages.
//!
//! Two runners on different login nodes that share a cache need a filesystem whose `flock` is
//! coherent across clients: NFSv4 (Linux emulates flock with NFS byte-range locks), Lustre
//! mounted with `-o flock` (not `localflock`), GPFS, BeeGFS.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// A held lock; released on drop (or when the process dies).
#[derive(Debug)]
pub struct InstanceLock {
    file: File,
    path: PathBuf,
}

fn flock(file: &File, op: libc::c_int) -> io::Result<bool> {
    loop {
        // SAFETY: flock on a valid, open file descriptor.
        let r = unsafe { libc::flock(file.as_raw_fd(), op) };
        if r == 0 {
            return Ok(true);
        }
        let e = io::Error::last_os_error();
        match e.raw_os_error() {
            Some(libc::EWOULDBLOCK) => return Ok(false),
            Some(libc::EINTR) => continue,
            _ => return Err(e),
        }
    }
}

impl InstanceLock {
    /// Takes the lock at `path` without waiting; `Ok(None)` when another process holds it.
    pub fn try_acquire(path: &Path) -> io::Result<Option<InstanceLock>> {
        Self::acquire_with(path, libc::LOCK_EX | libc::LOCK_NB)
    }

    /// Takes the lock at `path`, waiting for its holder to finish (or die).
    pub fn acquire(path: &Path) -> io::Result<InstanceLock> {
        Self::acquire_with(path, libc::LOCK_EX).map(|l| l.expect("blocking flock returns only when held"))
    }

    fn acquire_with(path: &Path, op: libc::c_int) -> io::Result<Option<InstanceLock>> {
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        let mut file = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(path)?;
        if !flock(&file, op)? {
            return Ok(None);
        }
        // Who holds it, for messages only: a full disk must not keep a run from locking.
        let _ = file.set_len(0).and_then(|_| file.rewind()).and_then(|_| write!(file, "{} {}", std::process::id(), crate::env_facts::hostname()));
        Ok(Some(InstanceLock { file, path: path.to_path_buf() }))
    }

    /// The lock file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for InstanceLock {
    fn drop(&mut self) {
        let _ = flock(&self.file, libc::LOCK_UN);
    }
}

/// "pid 123 on node7": this process, as [`holder`] describes a lock's holder and a Slurm job
/// record its runner.
pub fn this_process() -> String {
    format!("pid {} on {}", std::process::id(), crate::env_facts::hostname())
}

/// Who holds the lock at `path` ("pid 123 on node7"), if a live process does.
pub fn holder(path: &Path) -> Option<String> {
    let mut file = File::open(path).ok()?;
    if flock(&file, libc::LOCK_SH | libc::LOCK_NB).ok()? {
        let _ = flock(&file, libc::LOCK_UN);
        return None;
    }
    let mut s = String::new();
    file.read_to_string(&mut s).ok()?;
    let mut f = s.split_whitespace();
    let pid: u32 = f.next()?.parse().ok()?;
    Some(match f.next() {
        Some(host) => format!("pid {pid} on {host}"),
        None => format!("pid {pid}"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exclusive_and_released_on_drop() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x.lock");
        let l = InstanceLock::try_acquire(&p).unwrap().unwrap();
        assert!(InstanceLock::try_acquire(&p).unwrap().is_none());
        assert_eq!(holder(&p), Some(format!("pid {} on {}", std::process::id(), crate::env_facts::hostname())));
        drop(l);
        assert_eq!(holder(&p), None);
        assert!(InstanceLock::try_acquire(&p).unwrap().is_some());
    }
}
