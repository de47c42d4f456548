//! The toy profile end to end: every stage binary, run by the runner, twice, in two places.

use flypipe_e2e::{python, Project};
use std::process::Command;

#[test]
fn toy_study_runs_is_cached_and_reproducible() {
    let a = Project::new();
    let text = a.ok(&["-p", "toy", "run", "all", "-j", "2"]);
    assert!(text.contains(" 0 failed, 0 skipped"), "{text}");
    let lock = a.lock();
    let instances = lock["instances"].as_object().expect("instances");
    assert!(!instances.is_empty());
    // Every output says where its data came from; the toy profile never claims FlyWire, and
    // everything made from the connectome says it is synthetic.
    for name in instances.keys() {
        let m = a.manifest(name);
        let source = m["metrics"]["data_source"].as_str().unwrap_or_else(|| panic!("{name}: metrics has no data_source: {}", m["metrics"]));
        assert!(!source.to_lowercase().contains("flywire"), "{name}: data_source {source}");
        if ["synthetic", "connectome", "controls"].contains(&name.as_str()) {
            assert!(source.starts_with("synthetic"), "{name}: data_source {source}");
        }
    }
    // An unchanged rerun costs nothing.
    let again = a.ok(&["-p", "toy", "run", "all"]);
    assert!(again.contains(&format!("0 ran, {} cached", instances.len())), "{again}");
    // The same seed and config give the same bytes, wherever the project is.
    let b = Project::new();
    b.ok(&["-p", "toy", "run", "all"]);
    for (name, inst) in instances {
        assert_eq!(inst["output_hash"], b.lock()["instances"][name]["output_hash"], "{name} is not reproducible");
    }
    assert!(a.ok(&["verify"]).contains(" 0 corrupt"));
}

#[test]
fn toy_outputs_open_from_python() {
    let p = Project::new();
    p.ok(&["-p", "toy", "run", "all"]);
    let mut dirs = Vec::new();
    for (name, inst) in p.lock()["instances"].as_object().unwrap() {
        dirs.push((name.clone(), p.entry(inst["key"].as_str().unwrap()).join("out")));
    }
    // Parquet with pyarrow, safetensors with safetensors.numpy, JSON with json: every file.
    let script = r#"
import json, pathlib, sys
import pyarrow.parquet as pq
from safetensors.numpy import load_file
n = 0
for d in sys.argv[1:]:
    for f in sorted(pathlib.Path(d).rglob("*")):
        if f.suffix == ".parquet":
            t = pq.read_table(f); assert t.num_rows >= 0; n += 1
        elif f.suffix == ".safetensors":
            arrays = load_file(str(f)); assert arrays, f; n += 1
        elif f.suffix == ".json":
            json.loads(f.read_text()); n += 1
print(n)
"#;
    let o = Command::new(python()).arg("-c").arg(script).args(dirs.iter().map(|(_, d)| d)).output().expect("run the venv python");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let n: usize = String::from_utf8_lossy(&o.stdout).trim().parse().unwrap();
    assert!(n >= dirs.len(), "only {n} readable files in {dirs:?}");

    // The published tables: the paper's structure (rows, metrics, columns, the paper's numbers),
    // with our numbers masked, since they move with any change upstream.
    let tables = p.path().join("paper-tables");
    for name in ["table1_topologies", "table1_topologies_il", "table_snn", "table_ablation", "table_il_kl_return"] {
        for ext in ["md", "tex"] {
            assert!(tables.join(format!("{name}.{ext}")).exists(), "{name}.{ext} not published");
        }
    }
    let md = std::fs::read_to_string(tables.join("table1_topologies.md")).unwrap();
    assert!(md.contains("Data: synthetic connectome for the graph models; no connectome for MLP") && md.contains("profile: toy"), "the caption must name the data source and profile: {md}");
    insta::assert_snapshot!("toy_table1_structure", mask_ours(&md));
}

/// Our numbers (and their bold marks) replaced by `#`, the paper's rows kept, the caption dropped.
fn mask_ours(md: &str) -> String {
    md.lines()
        .filter(|l| l.starts_with('|'))
        .map(|l| {
            if l.contains(", paper |") || l.starts_with("| Model |") {
                return l.to_string();
            }
            let mut out = String::new();
            let mut in_num = false;
            for c in l.chars() {
                if c.is_ascii_digit() || (in_num && c == '.') {
                    if !in_num {
                        out.push('#');
                    }
                    in_num = true;
                } else {
                    in_num = false;
                    out.push(c);
                }
            }
            // Which of our rows is best moves with the numbers too.
            out.replace("**#**", "#")
        })
        .collect::<Vec<_>>()
        .join("\n")
}
