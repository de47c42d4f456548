//! `./flypipe run` builds with `cargo build --bins`, `./flypipe test` with `cargo test`. If the two
//! resolve different features for a shared crate, every crate above it (torch-sys, tch,
//! mujoco-rs, parquet...) compiles twice. This test keeps the two resolutions equal.

use std::collections::BTreeSet;
use std::process::Command;

fn features(edges: &str) -> BTreeSet<String> {
    let o = Command::new(env!("CARGO"))
        .current_dir(flypipe_e2e::repo())
        .args(["tree", "--workspace", "--offline", "-e", edges, "-f", "{p} [{f}]", "--prefix", "none"])
        .output()
        .expect("cargo tree");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).lines().filter(|l| !l.ends_with("(*)")).map(String::from).collect()
}

#[test]
fn binaries_and_tests_resolve_the_same_features() {
    let bins = features("normal,build");
    let tests = features("normal,build,dev");
    // Crates only tests use may appear; a crate in both must have the same features.
    let name = |l: &String| l.split(" [").next().unwrap().to_string();
    let bin_names: BTreeSet<String> = bins.iter().map(name).collect();
    let differing: Vec<&String> = tests.iter().filter(|l| !bins.contains(*l) && bin_names.contains(&name(l))).collect();
    assert!(differing.is_empty(), "features differ between `cargo build --bins` and `cargo test` for: {differing:#?}");
}
