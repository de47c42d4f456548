//! Build-script helper: embed the run-time search path (rpath) of the native libraries that
//! flypipe links dynamically, so that binaries, tests and examples start without
//! `LD_LIBRARY_PATH`.
//!
//! Neither `torch-sys` nor `mujoco-rs` put an rpath on the final binary, and a
//! `cargo:rustc-link-arg` only applies to the targets of the package whose build script prints
//! it. So every package whose binaries or tests link libtorch or MuJoCo carries a tiny `build.rs`:
//!
//! ```no_run
//! // build.rs, in `fn main()`:
//! flypipe_build::rpath_for(&["torch", "mujoco"]);
//! ```
//!
//! with `flypipe-build` as a build-dependency. The library folders come from the same
//! environment variables the `-sys` crates read (set for the workspace in `.cargo/config.toml`,
//! pointing into the venv that `scripts/setup.sh` makes).

#![deny(missing_docs)]

use std::path::PathBuf;

/// Names accepted by [`rpath_for`] and [`rpath_dirs`].
pub const KNOWN_LIBS: [&str; 2] = ["torch", "mujoco"];

/// Environment variables that decide where each library is found; a build script that uses
/// them must be rerun when they change.
const WATCHED_VARS: [&str; 6] = [
    "LIBTORCH",
    "LIBTORCH_LIB",
    "LIBTORCH_USE_PYTORCH",
    "DEP_TCH_LIBTORCH_LIB",
    "MUJOCO_DYNAMIC_LINK_DIR",
    "MUJOCO_STATIC_LINK_DIR",
];

/// Print the `cargo:` lines that embed an rpath for each named library (`"torch"` and/or
/// `"mujoco"`) into every binary, test and example of the calling package, plus
/// `cargo:rerun-if-env-changed` for the variables consulted. Call it from `build.rs`.
///
/// - `"torch"`: the libtorch `lib/` folder. `DEP_TCH_LIBTORCH_LIB` (exported by `torch-sys`
///   to packages that depend on it directly) wins; otherwise `$LIBTORCH_LIB/lib`, then
///   `$LIBTORCH/lib`, the same precedence `torch-sys` 0.26 uses.
/// - `"mujoco"`: `$MUJOCO_DYNAMIC_LINK_DIR`. Nothing is emitted when MuJoCo is linked
///   statically (`MUJOCO_STATIC_LINK_DIR` set).
///
/// # Panics
/// On an unknown library name, or when no folder can be found (run `scripts/setup.sh`), so a
/// misconfigured build fails at build time instead of producing a binary that cannot start.
pub fn rpath_for(libs: &[&str]) {
    for var in WATCHED_VARS {
        println!("cargo:rerun-if-env-changed={var}");
    }
    match rpath_dirs(libs, |k| std::env::var(k).ok()) {
        Ok(dirs) => {
            for dir in dirs {
                println!("cargo:rustc-link-arg=-Wl,-rpath,{}", dir.display());
            }
        }
        Err(msg) => panic!("flypipe-build: {msg}"),
    }
}

/// The rpath folders [`rpath_for`] would embed, reading variables through `getenv`
/// (pure; for tests and for tools that want the same answer). Duplicates are removed, order
/// follows `libs`.
///
/// # Errors
/// A message naming the unknown library or the missing/unusable variable.
pub fn rpath_dirs(
    libs: &[&str],
    getenv: impl Fn(&str) -> Option<String>,
) -> Result<Vec<PathBuf>, String> {
    let nonempty = |k: &str| getenv(k).filter(|v| !v.is_empty());
    let mut dirs: Vec<PathBuf> = Vec::new();
    for &lib in libs {
        let dir = match lib {
            "torch" => {
                if let Some(d) = nonempty("DEP_TCH_LIBTORCH_LIB") {
                    Some(PathBuf::from(d))
                } else if let Some(d) = nonempty("LIBTORCH_LIB") {
                    Some(PathBuf::from(d).join("lib"))
                } else if let Some(d) = nonempty("LIBTORCH") {
                    Some(PathBuf::from(d).join("lib"))
                } else {
                    return Err(
                        "no libtorch folder: set LIBTORCH (the workspace's .cargo/config.toml \
                         does; run scripts/setup.sh to create the venv it points into)"
                            .into(),
                    );
                }
            }
            "mujoco" => {
                if nonempty("MUJOCO_STATIC_LINK_DIR").is_some() {
                    None
                } else if let Some(d) = nonempty("MUJOCO_DYNAMIC_LINK_DIR") {
                    Some(PathBuf::from(d))
                } else {
                    return Err(
                        "no MuJoCo folder: set MUJOCO_DYNAMIC_LINK_DIR (the workspace's \
                         .cargo/config.toml does; run scripts/setup.sh to create it)"
                            .into(),
                    );
                }
            }
            other => {
                return Err(format!("unknown library {other:?}; known: {KNOWN_LIBS:?}"));
            }
        };
        if let Some(dir) = dir {
            if !dir.is_absolute() {
                return Err(format!(
                    "the {lib} library folder {} is not an absolute path",
                    dir.display()
                ));
            }
            if !dirs.contains(&dir) {
                dirs.push(dir);
            }
        }
    }
    Ok(dirs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> =
            pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn torch_precedence() {
        let e = env(&[("LIBTORCH", "/a/torch"), ("LIBTORCH_LIB", "/b")]);
        assert_eq!(rpath_dirs(&["torch"], &e).unwrap(), vec![PathBuf::from("/b/lib")]);
        let e = env(&[("LIBTORCH", "/a/torch"), ("DEP_TCH_LIBTORCH_LIB", "/c/lib")]);
        assert_eq!(rpath_dirs(&["torch"], &e).unwrap(), vec![PathBuf::from("/c/lib")]);
        let e = env(&[("LIBTORCH", "/a/torch")]);
        assert_eq!(rpath_dirs(&["torch"], &e).unwrap(), vec![PathBuf::from("/a/torch/lib")]);
    }

    #[test]
    fn mujoco_and_errors() {
        let e = env(&[("MUJOCO_DYNAMIC_LINK_DIR", "/m/lib"), ("LIBTORCH", "/t")]);
        assert_eq!(
            rpath_dirs(&["torch", "mujoco", "mujoco"], &e).unwrap(),
            vec![PathBuf::from("/t/lib"), PathBuf::from("/m/lib")]
        );
        let e = env(&[("MUJOCO_STATIC_LINK_DIR", "/s"), ("MUJOCO_DYNAMIC_LINK_DIR", "/m")]);
        assert!(rpath_dirs(&["mujoco"], &e).unwrap().is_empty());
        assert!(rpath_dirs(&["mujoco"], env(&[])).is_err());
        assert!(rpath_dirs(&["torch"], env(&[])).is_err());
        assert!(rpath_dirs(&["cuda"], env(&[])).is_err());
        assert!(rpath_dirs(&["mujoco"], env(&[("MUJOCO_DYNAMIC_LINK_DIR", "rel")])).is_err());
    }
}
