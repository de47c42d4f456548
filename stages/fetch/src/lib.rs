//! Downloading the FlyWire v783 tables: resume, retry with back-off, progress, checksum pins,
//! temporary names, and a mirror.
//!
//! - Origins: the Codex bucket for the CSV.gz tables, Zenodo record 10676866 for the Feather
//!   file ([`origin_url`]). `mirror` replaces the origin: a local folder (files are copied) or an
//!   `http://` base URL (e.g. `http://127.0.0.1:8000`), each holding the files by name.
//! - Each file downloads into `<scratch>/<name>.part`; an interrupted download resumes from
//!   there with a `Range` request (a server that ignores it restarts from zero). Only when the
//!   size matches `Content-Length` and the sha256 matches its pin is the file moved to its final
//!   name in the output folder. A checksum mismatch deletes the partial file.
//! - Pins (`files: {name: sha256}`) come from `pipeline.yaml`; an empty pin is recorded from
//!   the first download, reported in the metrics and `source.json` (`pins_recorded`), and
//!   should then be written into `pipeline.yaml`, after which a changed file is an error.
//! - Retries (with back-off `backoff_ms * 2^k`) cover timeouts, dropped connections,
//!   truncated bodies and HTTP 5xx. A 404 fails at once. A host that cannot be resolved or
//!   reached on the first attempt (refused, or no connection within `connect_timeout_s`, 10 s)
//!   fails at once too (offline), with a message saying what to download and where to put it,
//!   or which mirror to set.

#![deny(missing_docs)]

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Codex bucket of FlyWire FAFB v783 tables.
pub const CODEX_BASE: &str = "https://storage.googleapis.com/flywire-data/codex/data/fafb/783";
/// Zenodo record 10676866 (v783.0).
pub const ZENODO_BASE: &str = "https://zenodo.org/records/10676866/files";

/// Parameters of the `fetch` stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FetchParams {
    /// `""` for the public origins, else a folder or an `http(s)://` base URL.
    pub mirror: String,
    /// File name -> pinned sha256 (lower-case hex; `""` = record on first download).
    pub files: BTreeMap<String, String>,
    /// Attempts per file.
    pub retries: u32,
    /// Read timeout per request (waiting for the response head), seconds.
    pub timeout_s: u64,
    /// Connect timeout, seconds; a first connection that times out counts as offline.
    #[serde(default = "default_connect")]
    pub connect_timeout_s: u64,
    /// First back-off, milliseconds (doubles per retry).
    #[serde(default = "default_backoff")]
    pub backoff_ms: u64,
}

fn default_backoff() -> u64 {
    1000
}

fn default_connect() -> u64 {
    10
}

/// The public URL of a FlyWire v783 file.
pub fn origin_url(name: &str) -> String {
    if name.ends_with(".feather") || name.ends_with(".npy") {
        format!("{ZENODO_BASE}/{name}?download=1")
    } else {
        format!("{CODEX_BASE}/{name}")
    }
}

/// Lower-case hex sha256 of a file.
pub fn sha256_file(path: &Path) -> Result<String> {
    let mut f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// Why one attempt failed.
#[derive(Debug)]
enum Attempt {
    /// Worth another try (the partial file is kept for resuming).
    Retry(String),
    /// Final.
    Fatal(anyhow::Error),
}

fn agent(timeout_s: u64, connect_s: u64) -> ureq::Agent {
    // ring is deprecated in rustls 0.23.48 only for lacking post-quantum key exchange; it is
    // enough to fetch public data and compiles much faster than aws-lc-rs.
    #[allow(deprecated)]
    let _ = rustls::crypto::ring::default_provider().install_default();
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_resolve(Some(Duration::from_secs(connect_s)))
        .timeout_connect(Some(Duration::from_secs(connect_s)))
        .timeout_recv_response(Some(Duration::from_secs(timeout_s)))
        .timeout_recv_body(None)
        .timeout_per_call(None)
        .build()
        .into()
}

fn offline_hint(name: &str, url: &str, out: &Path) -> String {
    format!(
        "cannot reach the origin of {name} ({url}); offline? Download it by hand from {url} into a folder, \
         e.g. data/downloads/, and set fetch.mirror to that folder (or to an http://127.0.0.1 server holding it); \
         the stage would have put it in {}",
        out.display()
    )
}

/// One HTTP attempt: resume `part` from its current length.
fn http_attempt(agent: &ureq::Agent, url: &str, name: &str, part: &Path, out: &Path, first: bool) -> Result<(), Attempt> {
    let have = std::fs::metadata(part).map(|m| m.len()).unwrap_or(0);
    let mut req = agent.get(url);
    if have > 0 {
        req = req.header("Range", format!("bytes={have}-"));
    }
    let resp = match req.call() {
        Ok(r) => r,
        Err(e) => {
            let text = e.to_string();
            let unreachable = matches!(
                e,
                ureq::Error::HostNotFound
                    | ureq::Error::ConnectionFailed
                    | ureq::Error::Timeout(ureq::Timeout::Connect | ureq::Timeout::Resolve)
            )
                || matches!(&e, ureq::Error::Io(io) if matches!(io.kind(),
                    std::io::ErrorKind::ConnectionRefused | std::io::ErrorKind::NotFound
                    | std::io::ErrorKind::AddrNotAvailable | std::io::ErrorKind::NetworkUnreachable
                    | std::io::ErrorKind::HostUnreachable));
            if unreachable && first {
                return Err(Attempt::Fatal(anyhow::anyhow!("{} ({text})", offline_hint(name, url, out))));
            }
            return Err(Attempt::Retry(format!("request failed: {text}")));
        }
    };
    let status = resp.status().as_u16();
    let (append, total) = match status {
        200 => (false, None),
        206 => (true, None),
        404 => return Err(Attempt::Fatal(anyhow::anyhow!("{url}: HTTP 404, {name} is not there (wrong mirror or file name?)"))),
        416 => return Ok(()), // nothing left to send: the partial file is complete (checksum decides)
        s if s >= 500 => return Err(Attempt::Retry(format!("HTTP {s}"))),
        s => return Err(Attempt::Fatal(anyhow::anyhow!("{url}: HTTP {s}"))),
    };
    let len: Option<u64> = resp.headers().get("content-length").and_then(|v| v.to_str().ok()).and_then(|v| v.parse().ok());
    let expected_total = total.or(len.map(|l| if append { have + l } else { l }));
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .append(append)
        .truncate(!append)
        .open(part)
        .map_err(|e| Attempt::Fatal(anyhow::anyhow!("writing {}: {e}", part.display())))?;
    let mut got = if append { have } else { 0 };
    let mut reader = resp.into_body().into_reader();
    let mut buf = vec![0u8; 1 << 16];
    let mut next_report = got + (64 << 20);
    loop {
        let n = match reader.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) => {
                let _ = file.flush();
                return Err(Attempt::Retry(format!("connection dropped after {got} bytes: {e}")));
            }
        };
        file.write_all(&buf[..n]).map_err(|e| Attempt::Fatal(anyhow::anyhow!("writing {}: {e}", part.display())))?;
        got += n as u64;
        if got >= next_report {
            match expected_total {
                Some(t) => eprintln!("fetch {name}: {} / {} MiB ({:.0} %)", got >> 20, t >> 20, 100.0 * got as f64 / t as f64),
                None => eprintln!("fetch {name}: {} MiB", got >> 20),
            }
            next_report += 64 << 20;
        }
    }
    file.flush().map_err(|e| Attempt::Fatal(e.into()))?;
    if let Some(t) = expected_total {
        if got < t {
            return Err(Attempt::Retry(format!("truncated: got {got} of {t} bytes")));
        }
    }
    Ok(())
}

/// Downloads (or copies from a folder mirror) one file into `out/<name>`, verifying `pin`.
/// Returns `(sha256, bytes, url, recorded)`.
pub fn fetch_one(p: &FetchParams, name: &str, pin: &str, out: &Path, scratch: &Path) -> Result<(String, u64, String, bool)> {
    if name.contains('/') || name.contains("..") || name.is_empty() {
        bail!("fetch: bad file name {name:?}");
    }
    std::fs::create_dir_all(scratch)?;
    let part = scratch.join(format!("{name}.part"));
    let fin = out.join(name);
    let url;
    if p.mirror.is_empty() || p.mirror.starts_with("http://") || p.mirror.starts_with("https://") {
        url = if p.mirror.is_empty() { origin_url(name) } else { format!("{}/{name}", p.mirror.trim_end_matches('/')) };
        let agent = agent(p.timeout_s, p.connect_timeout_s);
        let mut last = String::new();
        let mut ok = false;
        for k in 0..p.retries.max(1) {
            match http_attempt(&agent, &url, name, &part, out, k == 0) {
                Ok(()) => {
                    ok = true;
                    break;
                }
                Err(Attempt::Fatal(e)) => return Err(e),
                Err(Attempt::Retry(why)) => {
                    eprintln!("fetch {name}: attempt {} of {} failed: {why}", k + 1, p.retries.max(1));
                    last = why;
                    if k + 1 < p.retries.max(1) {
                        std::thread::sleep(Duration::from_millis(p.backoff_ms.saturating_mul(1 << k.min(10))));
                    }
                }
            }
        }
        if !ok {
            bail!("{url}: gave up after {} attempts: {last} (partial download kept for resuming: {})", p.retries.max(1), part.display());
        }
    } else {
        let src = PathBuf::from(&p.mirror).join(name);
        url = src.display().to_string();
        if !src.is_file() {
            bail!(
                "{} is missing: download {} from {} and put it there (mirror = {})",
                src.display(),
                name,
                origin_url(name),
                p.mirror
            );
        }
        std::fs::copy(&src, &part).with_context(|| format!("copying {}", src.display()))?;
    }
    let sum = sha256_file(&part)?;
    let recorded = pin.is_empty();
    if !recorded && !sum.eq_ignore_ascii_case(pin.trim()) {
        let _ = std::fs::remove_file(&part);
        bail!("{name}: checksum mismatch from {url}: sha256 {sum}, pinned {pin}; the download was deleted, nothing kept");
    }
    if recorded {
        eprintln!("fetch {name}: no pin yet; recorded sha256 {sum}: put `{name}: \"{sum}\"` under fetch.files in pipeline.yaml");
    }
    let bytes = std::fs::metadata(&part)?.len();
    if std::fs::rename(&part, &fin).is_err() {
        std::fs::copy(&part, &fin).with_context(|| format!("moving {} to {}", part.display(), fin.display()))?;
        std::fs::remove_file(&part)?;
    }
    Ok((sum, bytes, url, recorded))
}

/// Pins recorded by earlier first downloads: a JSON object file name -> sha256, kept at
/// `data/pins/flywire-v783.json` in the project so that a pin left empty in `pipeline.yaml`
/// is still enforced after the first download. A pin written in `pipeline.yaml` wins.
pub fn read_recorded_pins(path: &Path) -> Result<BTreeMap<String, String>> {
    match std::fs::read_to_string(path) {
        Ok(t) => serde_json::from_str(&t).with_context(|| format!("{}: expected a JSON object of file name -> sha256", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(BTreeMap::new()),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Fetches every file of `p.files` into `out` and writes `source.json`; returns the metrics.
/// With `pins_file`, pins missing from `p.files` are taken from it, and new ones recorded there.
pub fn fetch_all(p: &FetchParams, out: &Path, scratch: &Path, pins_file: Option<&Path>) -> Result<Value> {
    if p.files.is_empty() {
        bail!("fetch: `files` is empty");
    }
    let mut known = match pins_file {
        Some(f) => read_recorded_pins(f)?,
        None => BTreeMap::new(),
    };
    let mut files = serde_json::Map::new();
    let mut recorded = serde_json::Map::new();
    for (name, pin) in &p.files {
        let pin = if pin.is_empty() { known.get(name).cloned().unwrap_or_default() } else { pin.clone() };
        let (sum, bytes, url, rec) = fetch_one(p, name, &pin, out, scratch)?;
        files.insert(name.clone(), json!({"sha256": sum, "bytes": bytes, "url": url}));
        if rec {
            recorded.insert(name.clone(), json!(sum));
            known.insert(name.clone(), sum.clone());
        }
    }
    if let (Some(f), false) = (pins_file, recorded.is_empty()) {
        std::fs::create_dir_all(f.parent().unwrap_or(Path::new(".")))?;
        let tmp = f.with_extension("json.tmp");
        std::fs::write(&tmp, serde_json::to_string_pretty(&known)? + "\n")?;
        std::fs::rename(&tmp, f).with_context(|| format!("recording pins in {}", f.display()))?;
        eprintln!("fetch: recorded {} new pin(s) in {}; later downloads must match them", recorded.len(), f.display());
    }
    let source = json!({
        "data_source": "flywire-v783",
        "version": "783",
        "mirror": p.mirror,
        "files": files,
        "pins_recorded": recorded,
        "licence": "Codex tables CC BY-NC 4.0 (flywire.ai); Zenodo 10676866 CC BY 4.0",
    });
    let mut s = serde_json::to_string_pretty(&source)?;
    s.push('\n');
    std::fs::write(out.join("source.json"), s)?;
    Ok(json!({"data_source": "flywire-v783", "files": files.len(), "pins_recorded": recorded}))
}
