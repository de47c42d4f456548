//! The fetch stage against a real HTTP server on 127.0.0.1: a good download, a resumed one, a
//! truncated one, a corrupted one, a 404, an unreachable origin, and a folder mirror.

use stage_fetch::{fetch_all, sha256_file, FetchParams};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn body() -> Vec<u8> {
    let mut x = 0x1234_5678u32;
    (0..300_000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x as u8
        })
        .collect()
}

fn sha(b: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(b).iter().map(|x| format!("{x:02x}")).collect()
}

/// A tiny HTTP/1.1 server; stops when dropped (and after 60 s or 200 connections regardless).
/// (path, Range start) per request.
type Log = Arc<Mutex<Vec<(String, Option<u64>)>>>;

struct Server {
    port: u16,
    log: Log,
    stop: Arc<AtomicBool>,
}

impl Server {
    fn start() -> Server {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        l.set_nonblocking(true).unwrap();
        let port = l.local_addr().unwrap().port();
        let log = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (log2, stop2) = (log.clone(), stop.clone());
        let flaky_count = Arc::new(AtomicU32::new(0));
        std::thread::spawn(move || {
            let t0 = Instant::now();
            let mut served = 0;
            while !stop2.load(Ordering::SeqCst) && t0.elapsed() < Duration::from_secs(60) && served < 200 {
                match l.accept() {
                    Ok((s, _)) => {
                        served += 1;
                        let _ = handle(s, &log2, &flaky_count);
                    }
                    Err(_) => std::thread::sleep(Duration::from_millis(5)),
                }
            }
        });
        Server { port, log, stop }
    }
    fn url(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }
    fn requests(&self, path: &str) -> Vec<Option<u64>> {
        self.log.lock().unwrap().iter().filter(|(p, _)| p == path).map(|(_, r)| *r).collect()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

fn handle(mut s: TcpStream, log: &Mutex<Vec<(String, Option<u64>)>>, flaky: &AtomicU32) -> std::io::Result<()> {
    s.set_nonblocking(false)?;
    s.set_read_timeout(Some(Duration::from_secs(5)))?;
    let mut req = Vec::new();
    let mut buf = [0u8; 1024];
    while !req.windows(4).any(|w| w == b"\r\n\r\n") {
        let n = s.read(&mut buf)?;
        if n == 0 {
            return Ok(());
        }
        req.extend_from_slice(&buf[..n]);
    }
    let text = String::from_utf8_lossy(&req).to_string();
    let path = text.split_whitespace().nth(1).unwrap_or("/").to_string();
    let range: Option<u64> = text
        .lines()
        .find(|l| l.to_ascii_lowercase().starts_with("range:"))
        .and_then(|l| l.split('=').nth(1))
        .and_then(|r| r.trim().trim_end_matches('-').parse().ok());
    log.lock().unwrap().push((path.clone(), range));
    let full = body();
    let mut corrupt = full.clone();
    corrupt[1000] ^= 0xff;
    let send = |s: &mut TcpStream, status: &str, len: usize, bytes: &[u8]| -> std::io::Result<()> {
        write!(s, "HTTP/1.1 {status}\r\nContent-Length: {len}\r\nConnection: close\r\n\r\n")?;
        s.write_all(bytes)?;
        s.flush()
    };
    match path.as_str() {
        "/good.bin" | "/corrupt.bin" => {
            let b = if path == "/good.bin" { &full } else { &corrupt };
            match range {
                Some(r) => send(&mut s, "206 Partial Content", b.len() - r as usize, &b[r as usize..]),
                None => send(&mut s, "200 OK", b.len(), b),
            }
        }
        "/flaky.bin" => {
            // First request: drop the connection after 100 kB; later ones honour Range.
            if flaky.fetch_add(1, Ordering::SeqCst) == 0 {
                send(&mut s, "200 OK", full.len(), &full[..100_000])
            } else {
                let r = range.unwrap_or(0) as usize;
                send(&mut s, "206 Partial Content", full.len() - r, &full[r..])
            }
        }
        "/truncated.bin" => send(&mut s, "200 OK", full.len(), &full[..150_000]),
        _ => send(&mut s, "404 Not Found", 9, b"not found"),
    }
}

struct Tmp(PathBuf);
impl Tmp {
    fn new(tag: &str) -> Tmp {
        static N: AtomicU32 = AtomicU32::new(0);
        let p = std::env::temp_dir().join(format!("flypipe-fetch-{tag}-{}-{}", std::process::id(), N.fetch_add(1, Ordering::SeqCst)));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        Tmp(p)
    }
}
impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn params(mirror: &str, files: &[(&str, &str)]) -> FetchParams {
    FetchParams {
        mirror: mirror.into(),
        files: files.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect::<BTreeMap<_, _>>(),
        retries: 3,
        timeout_s: 5,
        connect_timeout_s: 5,
        backoff_ms: 10,
    }
}

fn ls(p: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(p).map(|d| d.map(|e| e.unwrap().file_name().to_string_lossy().to_string()).collect()).unwrap_or_default();
    v.sort();
    v
}

#[test]
fn good_download_with_pin() {
    let srv = Server::start();
    let (out, scratch) = (Tmp::new("out"), Tmp::new("scratch"));
    let pin = sha(&body());
    let m = fetch_all(&params(&srv.url(), &[("good.bin", &pin)]), &out.0, &scratch.0, None).unwrap();
    assert_eq!(m["data_source"], "flywire-v783");
    assert_eq!(std::fs::read(out.0.join("good.bin")).unwrap(), body());
    assert_eq!(ls(&out.0), ["good.bin", "source.json"]);
    assert!(ls(&scratch.0).is_empty(), "no partial file left");
    let src: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.0.join("source.json")).unwrap()).unwrap();
    assert_eq!(src["files"]["good.bin"]["sha256"], pin.as_str());
    assert!(src["pins_recorded"].as_object().unwrap().is_empty());
}

#[test]
fn missing_pin_is_recorded_and_then_enforced() {
    let srv = Server::start();
    let (out, scratch) = (Tmp::new("out"), Tmp::new("scratch"));
    let m = fetch_all(&params(&srv.url(), &[("good.bin", "")]), &out.0, &scratch.0, None).unwrap();
    let recorded = m["pins_recorded"]["good.bin"].as_str().unwrap().to_string();
    assert_eq!(recorded, sha(&body()));
    assert_eq!(sha256_file(&out.0.join("good.bin")).unwrap(), recorded);
    // With the recorded pin, a changed file (corrupt.bin served under that pin) is an error.
    let out2 = Tmp::new("out");
    let e = fetch_all(&params(&srv.url(), &[("corrupt.bin", &recorded)]), &out2.0, &scratch.0, None).unwrap_err();
    assert!(format!("{e:#}").contains("checksum mismatch"));
}

#[test]
fn first_download_records_its_pin_in_the_pins_file_and_later_ones_must_match() {
    let srv = Server::start();
    let (out, scratch, data) = (Tmp::new("out"), Tmp::new("scratch"), Tmp::new("data"));
    let pins = data.0.join("pins/flywire-v783.json");
    fetch_all(&params(&srv.url(), &[("good.bin", "")]), &out.0, &scratch.0, Some(&pins)).unwrap();
    let recorded = stage_fetch::read_recorded_pins(&pins).unwrap();
    assert_eq!(recorded["good.bin"], sha(&body()));
    // The same download again matches the recorded pin and records nothing new.
    let out2 = Tmp::new("out");
    let m = fetch_all(&params(&srv.url(), &[("good.bin", "")]), &out2.0, &scratch.0, Some(&pins)).unwrap();
    assert!(m["pins_recorded"].as_object().unwrap().is_empty());
    // Bytes that differ from the recorded pin are an error, though pipeline.yaml pins nothing.
    std::fs::write(&pins, format!("{{\"good.bin\": \"{}\"}}", sha(b"other bytes"))).unwrap();
    let out3 = Tmp::new("out");
    let e = fetch_all(&params(&srv.url(), &[("good.bin", "")]), &out3.0, &scratch.0, Some(&pins)).unwrap_err();
    assert!(format!("{e:#}").contains("checksum mismatch"), "{e:#}");
    assert!(ls(&out3.0).is_empty(), "nothing kept");
}

#[test]
fn interrupted_download_resumes_with_range() {
    let srv = Server::start();
    let (out, scratch) = (Tmp::new("out"), Tmp::new("scratch"));
    fetch_all(&params(&srv.url(), &[("flaky.bin", &sha(&body()))]), &out.0, &scratch.0, None).unwrap();
    assert_eq!(std::fs::read(out.0.join("flaky.bin")).unwrap(), body());
    assert_eq!(srv.requests("/flaky.bin"), vec![None, Some(100_000)], "second request resumes at 100 kB");
}

#[test]
fn truncated_download_fails_and_keeps_nothing_final() {
    let srv = Server::start();
    let (out, scratch) = (Tmp::new("out"), Tmp::new("scratch"));
    let e = fetch_all(&params(&srv.url(), &[("truncated.bin", "")]), &out.0, &scratch.0, None).unwrap_err();
    let e = format!("{e:#}");
    assert!(e.contains("gave up after 3 attempts") && e.contains("truncated.bin"), "{e}");
    assert!(ls(&out.0).is_empty(), "nothing final: {:?}", ls(&out.0));
    assert_eq!(srv.requests("/truncated.bin").len(), 3);
}

#[test]
fn corrupted_download_is_a_clear_error_and_deleted() {
    let srv = Server::start();
    let (out, scratch) = (Tmp::new("out"), Tmp::new("scratch"));
    let e = fetch_all(&params(&srv.url(), &[("corrupt.bin", &sha(&body()))]), &out.0, &scratch.0, None).unwrap_err();
    let e = format!("{e:#}");
    assert!(e.contains("corrupt.bin: checksum mismatch") && e.contains("nothing kept"), "{e}");
    assert!(ls(&out.0).is_empty());
    assert!(ls(&scratch.0).is_empty(), "partial deleted: {:?}", ls(&scratch.0));
}

#[test]
fn not_found_fails_at_once() {
    let srv = Server::start();
    let (out, scratch) = (Tmp::new("out"), Tmp::new("scratch"));
    let e = fetch_all(&params(&srv.url(), &[("nothere.bin", "")]), &out.0, &scratch.0, None).unwrap_err();
    assert!(format!("{e:#}").contains("HTTP 404"), "{e:#}");
    assert_eq!(srv.requests("/nothere.bin").len(), 1, "no retries on 404");
    assert!(ls(&out.0).is_empty());
}

#[test]
fn unreachable_origin_fails_at_once_with_instructions() {
    // Nothing listens on a port we bound and released.
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let (out, scratch) = (Tmp::new("out"), Tmp::new("scratch"));
    let mut p = params(&format!("http://127.0.0.1:{port}"), &[("classification.csv.gz", "")]);
    p.retries = 5;
    p.backoff_ms = 2000;
    let t = Instant::now();
    let e = format!("{:#}", fetch_all(&p, &out.0, &scratch.0, None).unwrap_err());
    assert!(t.elapsed() < Duration::from_secs(3), "took {:?}", t.elapsed());
    assert!(e.contains("offline?") && e.contains("fetch.mirror") && e.contains("classification.csv.gz"), "{e}");
}

#[test]
fn folder_mirror() {
    let (mirror, out, scratch) = (Tmp::new("mirror"), Tmp::new("out"), Tmp::new("scratch"));
    std::fs::write(mirror.0.join("neurons.csv.gz"), body()).unwrap();
    let m = params(mirror.0.to_str().unwrap(), &[("neurons.csv.gz", &sha(&body()))]);
    fetch_all(&m, &out.0, &scratch.0, None).unwrap();
    assert_eq!(std::fs::read(out.0.join("neurons.csv.gz")).unwrap(), body());
    let m = params(mirror.0.to_str().unwrap(), &[("classification.csv.gz", "")]);
    let e = format!("{:#}", fetch_all(&m, &Tmp::new("out").0, &scratch.0, None).unwrap_err());
    assert!(e.contains("is missing") && e.contains("storage.googleapis.com"), "{e}");
}
