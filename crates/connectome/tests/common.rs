//! Shared helpers: temp folders and the toy synthetic data set.
#![allow(dead_code)]

use flypipe_connectome::synthetic::{FeatherCompression, Format, SyntheticParams};
use std::path::PathBuf;

/// A fresh empty folder under the system temp dir, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> TempDir {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let p = std::env::temp_dir().join(format!("flypipe-conn-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap();
        TempDir(p)
    }
    pub fn path(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The toy profile's synthetic parameters.
pub fn toy(compression: FeatherCompression) -> SyntheticParams {
    SyntheticParams {
        neurons: 300,
        mean_degree: 25.0,
        seed: 0,
        formats: vec![Format::Csv, Format::Feather],
        feather_compression: compression,
    }
}

/// Writes the toy data set into a new temp folder.
pub fn toy_dir(compression: FeatherCompression) -> TempDir {
    let d = TempDir::new("toy");
    flypipe_connectome::pipeline::synthetic_stage(d.path(), &toy(compression)).unwrap();
    d
}

/// Files in a folder (names, sorted).
pub fn listing(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().to_string()).collect();
    v.sort();
    v
}
