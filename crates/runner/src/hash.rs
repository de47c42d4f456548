//! Content hashing with blake3: single files (memory-mapped and multi-threaded above a size
//! threshold) and whole output folders.

use rayon::prelude::*;
use std::io;
use std::path::{Path, PathBuf};

/// Files at least this large are hashed memory-mapped with rayon; smaller ones are read.
pub const MMAP_THRESHOLD: u64 = 1 << 20;

/// blake3 of a file's bytes as lowercase hex.
pub fn hash_file(path: &Path) -> io::Result<String> {
    let len = std::fs::metadata(path)?.len();
    let mut h = blake3::Hasher::new();
    if len >= MMAP_THRESHOLD {
        h.update_mmap_rayon(path)?;
    } else {
        h.update_reader(std::fs::File::open(path)?)?;
    }
    Ok(h.finalize().to_hex().to_string())
}

/// blake3 of bytes as lowercase hex.
pub fn hash_bytes(bytes: &[u8]) -> String {
    blake3::hash(bytes).to_hex().to_string()
}

/// One file of a folder: its path relative to the folder (with `/`), size and hash.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FileHash {
    /// Relative path with `/` separators.
    pub path: String,
    /// Size in bytes.
    pub size: u64,
    /// blake3 hex of the content.
    pub hash: String,
}

/// Every regular file under `dir`, sorted by relative path. Symbolic links and other special
/// files are an error: an output must be bytes in the folder, not a pointer elsewhere.
pub fn list_files(dir: &Path) -> io::Result<Vec<(String, PathBuf)>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d)? {
            let e = e?;
            let t = e.file_type()?;
            let p = e.path();
            if t.is_dir() {
                stack.push(p);
            } else if t.is_file() {
                let rel = p.strip_prefix(dir).expect("under dir").to_string_lossy().replace('\\', "/");
                out.push((rel, p));
            } else {
                return Err(io::Error::other(format!("{}: not a regular file (links are not allowed in outputs)", p.display())));
            }
        }
    }
    out.sort();
    Ok(out)
}

/// Hashes every file under `dir` (files in parallel, big files multi-threaded).
pub fn hash_tree(dir: &Path) -> io::Result<Vec<FileHash>> {
    list_files(dir)?
        .into_par_iter()
        .map(|(rel, p)| Ok(FileHash { size: std::fs::metadata(&p)?.len(), hash: hash_file(&p)?, path: rel }))
        .collect()
}

/// The hash of a folder's content: blake3 over the sorted `(path, hash)` list. Two folders with
/// the same files and bytes have the same tree hash, whenever and wherever they were made.
pub fn tree_hash(files: &[FileHash]) -> String {
    let mut h = blake3::Hasher::new();
    h.update(b"flypipe-tree-v1\n");
    for f in files {
        h.update(f.path.as_bytes());
        h.update(b"\0");
        h.update(f.hash.as_bytes());
        h.update(b"\n");
    }
    h.finalize().to_hex().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tree_hash_depends_on_names_and_bytes_only() {
        let a = tempfile::tempdir().unwrap();
        let b = tempfile::tempdir().unwrap();
        for d in [a.path(), b.path()] {
            std::fs::create_dir_all(d.join("sub")).unwrap();
            std::fs::write(d.join("sub/x.txt"), b"hello").unwrap();
            std::fs::write(d.join("y.bin"), vec![7u8; (MMAP_THRESHOLD + 3) as usize]).unwrap();
        }
        let ha = hash_tree(a.path()).unwrap();
        assert_eq!(ha, hash_tree(b.path()).unwrap());
        assert_eq!(ha[0].path, "sub/x.txt");
        assert_eq!(ha[0].hash, hash_bytes(b"hello"));
        assert_eq!(ha[1].hash, hash_bytes(&vec![7u8; (MMAP_THRESHOLD + 3) as usize]));
        std::fs::write(b.path().join("sub/x.txt"), b"hellO").unwrap();
        assert_ne!(tree_hash(&ha), tree_hash(&hash_tree(b.path()).unwrap()));
    }

    #[test]
    fn links_are_rejected() {
        let a = tempfile::tempdir().unwrap();
        std::os::unix::fs::symlink("/etc/hostname", a.path().join("l")).unwrap();
        assert!(hash_tree(a.path()).unwrap_err().to_string().contains("not a regular file"));
    }
}
