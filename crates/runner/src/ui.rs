//! What a run prints: spinners with elapsed time and the stage's last log line on a terminal,
//! one plain line per event otherwise (CI logs, pipes).

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The run's output channel.
pub struct Ui {
    multi: Option<MultiProgress>,
}

/// A running instance's display; finish it with [`Running::done`].
pub struct Running {
    bar: Option<ProgressBar>,
    stop: Arc<AtomicBool>,
}

impl Ui {
    /// Spinners when stderr is a terminal (and `plain` is false), plain lines otherwise.
    pub fn new(plain: bool) -> Ui {
        let tty = !plain && std::io::stderr().is_terminal() && std::env::var_os("CI").is_none();
        Ui { multi: tty.then(|| MultiProgress::with_draw_target(ProgressDrawTarget::stderr())) }
    }

    /// Prints one line.
    pub fn line(&self, msg: &str) {
        match &self.multi {
            Some(m) => {
                let _ = m.println(msg);
            }
            None => eprintln!("{msg}"),
        }
    }

    /// Shows `instance` as running; on a terminal its log's last line follows the spinner.
    pub fn start(&self, instance: &str, log: PathBuf) -> Running {
        let stop = Arc::new(AtomicBool::new(false));
        let Some(m) = &self.multi else {
            eprintln!("run     {instance}");
            return Running { bar: None, stop };
        };
        let bar = m.add(ProgressBar::new_spinner());
        bar.set_style(ProgressStyle::with_template("{spinner} {prefix} [{elapsed_precise}] {wide_msg}").expect("valid template"));
        bar.set_prefix(instance.to_string());
        bar.enable_steady_tick(Duration::from_millis(120));
        let (b, s) = (bar.clone(), stop.clone());
        std::thread::spawn(move || {
            while !s.load(Ordering::Relaxed) {
                if let Some(last) = last_line(&log) {
                    b.set_message(last);
                }
                std::thread::sleep(Duration::from_millis(400));
            }
        });
        Running { bar: Some(bar), stop }
    }
}

impl Running {
    /// Removes the spinner without a line (the caller reports the outcome).
    pub fn clear(self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(b) = self.bar {
            b.finish_and_clear();
        }
    }

    /// Removes the spinner and prints the final line.
    pub fn done(self, ui: &Ui, msg: &str) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(b) = self.bar {
            b.finish_and_clear();
        }
        ui.line(msg);
    }
}

/// The last non-empty line of a log (from its final 4 KiB).
pub fn last_line(path: &std::path::Path) -> Option<String> {
    tail(path, 1).pop()
}

/// The last `n` non-empty lines of a log (from its final 64 KiB).
pub fn tail(path: &std::path::Path, n: usize) -> Vec<String> {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = std::fs::File::open(path) else { return Vec::new() };
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let start = len.saturating_sub(if n == 1 { 4096 } else { 65536 });
    if f.seek(SeekFrom::Start(start)).is_err() {
        return Vec::new();
    }
    let mut buf = Vec::new();
    let _ = f.read_to_end(&mut buf);
    let text = String::from_utf8_lossy(&buf);
    // Progress bars redraw with carriage returns; keep what is visible.
    let lines: Vec<String> = text
        .lines()
        .map(|l| l.rsplit('\r').next().unwrap_or(l).trim_end().to_string())
        .filter(|l| !l.is_empty())
        .collect();
    lines[lines.len().saturating_sub(n)..].to_vec()
}
