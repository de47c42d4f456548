//! The `connectome` binary under the stage protocol: a job file in, the graph folder and a
//! metrics record out; the wrong deps are refused.

use flypipe_connectome::pipeline::{self, ConnectomeParams};
use flypipe_connectome::synthetic::{FeatherCompression, Format, SyntheticParams};
use flypipe_stage::{Input, Job, JOB_ENV, JOB_FORMAT};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn tmp(tag: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("flypipe-stage-conn-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    std::fs::create_dir_all(&p).unwrap();
    p
}

fn job(root: &Path, inputs: &[(&str, &Path)]) -> Job {
    let params: BTreeMap<String, serde_json::Value> =
        serde_json::from_value(serde_json::to_value(ConnectomeParams::default()).unwrap()).unwrap();
    let out = root.join("out");
    std::fs::create_dir_all(&out).unwrap();
    Job {
        format: JOB_FORMAT,
        stage: "connectome".into(),
        instance: "connectome".into(),
        profile: "toy".into(),
        matrix: BTreeMap::new(),
        params,
        inputs: inputs
            .iter()
            .map(|(s, d)| {
                (s.to_string(), vec![Input { instance: s.to_string(), matrix: BTreeMap::new(), dir: d.to_path_buf(), hash: "h".into() }])
            })
            .collect(),
        out_dir: out,
        metrics_path: root.join("metrics.json"),
        scratch_dir: root.join("scratch"),
        project_dir: root.to_path_buf(),
        env: BTreeMap::new(),
        threads: 1,
    }
}

fn run(root: &Path, j: &Job) -> std::process::Output {
    let jp = root.join("job.json");
    std::fs::write(&jp, serde_json::to_string(j).unwrap()).unwrap();
    std::process::Command::new(env!("CARGO_BIN_EXE_connectome")).env(JOB_ENV, &jp).output().unwrap()
}

#[test]
fn connectome_binary_builds_from_synthetic_and_refuses_ambiguous_deps() {
    let root = tmp("bin");
    let data = root.join("synthetic");
    let p = SyntheticParams { neurons: 300, mean_degree: 25.0, seed: 0, formats: vec![Format::Feather], feather_compression: FeatherCompression::Zstd };
    pipeline::synthetic_stage(&data, &p).unwrap();

    let j = job(&root, &[("synthetic", &data)]);
    let o = run(&root, &j);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(root.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["data_source"], "synthetic");
    assert!(m["edges"].as_u64().unwrap() > 500);
    assert!(j.out_dir.join("w.csr.safetensors").is_file() && j.out_dir.join("nodes.parquet").is_file());

    let root2 = tmp("both");
    let o = run(&root2, &job(&root2, &[("synthetic", &data), ("fetch", &data)]));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("the profile must pick one"));

    let root3 = tmp("none");
    let o = run(&root3, &job(&root3, &[]));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("needs one of"));
    for r in [root, root2, root3] {
        let _ = std::fs::remove_dir_all(r);
    }
}
