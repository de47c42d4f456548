//! The `calibrate` binary under the stage protocol, on a 2 x 3 drive grid (both turn
//! directions measured: a two-sided map) at two CPG
//! frequencies with short measurements (real physics, the fast default settings): it writes a
//! calibration that `rollouts` can read, whose measurements walk the way the drives say, and it
//! refuses parameters with a typo, naming the field.

use flypipe_sim::calibrate::Calibration;
use flypipe_stage::{Job, JOB_ENV, JOB_FORMAT};
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn params() -> BTreeMap<String, Value> {
    [
        ("physics", serde_json::to_value(flypipe_sim::Physics::fast()).unwrap()),
        ("cpg_freqs", json!([12.0, 18.0])),
        ("ms", json!([0.5, 1.0])),
        ("deltas", json!([-0.6, 0.0, 0.6])),
        ("warmup_s", json!(0.1)),
        ("measure_steps", json!(60)),
        ("repeats", json!(1)),
        ("control_dt", json!(0.002)),
        ("paper_grid", json!([[2.0, 0.0], [3.0, 4.0], [3.0, 7.0]])),
        ("margin", json!(0.9)),
        ("seed", json!(0)),
        ("action_range", json!({"rule": "gait", "magnitude": 1.5, "margin": 0.25, "min_half_width": 0.1})),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

fn run(dir: &Path, params: BTreeMap<String, Value>) -> (std::process::Output, PathBuf) {
    let out = dir.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let job = Job {
        format: JOB_FORMAT,
        stage: "calibrate".into(),
        instance: "calibrate".into(),
        profile: "test".into(),
        matrix: BTreeMap::new(),
        params,
        inputs: BTreeMap::new(),
        out_dir: out.clone(),
        metrics_path: dir.join("metrics.json"),
        scratch_dir: dir.join("scratch"),
        project_dir: PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.."),
        env: BTreeMap::new(),
        threads: 2,
    };
    let jp = dir.join("job.json");
    std::fs::write(&jp, serde_json::to_string(&job).unwrap()).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_calibrate")).env(JOB_ENV, &jp).output().unwrap();
    (o, out)
}

#[test]
fn calibrates_a_small_grid_and_rollouts_can_read_it() {
    let tmp = tempfile::tempdir().unwrap();
    let (o, out) = run(tmp.path(), params());
    assert!(o.status.success(), "calibrate failed:\n{}", String::from_utf8_lossy(&o.stderr));
    let cal = Calibration::read(&out).unwrap();
    assert_eq!((cal.maps.len(), cal.envelopes.len()), (2, 2));
    for map in &cal.maps {
        assert_eq!(map.points.len(), 6);
        assert!(!map.mirrored());
        let at = |m: f64, d: f64| map.points.iter().find(|p| p.m == m && p.delta == d).unwrap();
        for p in &map.points {
            assert!(p.ok, "{} Hz m {} delta {}: the measurement walk terminated", map.cpg_freq, p.m, p.delta);
        }
        // A stronger drive walks faster; a left-right difference (delta > 0) turns left.
        assert!(at(1.0, 0.0).speed_cm_s > at(0.5, 0.0).speed_cm_s + 0.1, "{} Hz: {:?}", map.cpg_freq, map.points);
        assert!(at(1.0, 0.0).speed_cm_s > 0.3, "{} Hz walks: {:?}", map.cpg_freq, at(1.0, 0.0));
        assert!(at(1.0, 0.6).yaw_rate_rad_s > 0.5, "{} Hz turns left: {:?}", map.cpg_freq, at(1.0, 0.6));
        assert!(at(1.0, 0.0).yaw_rate_rad_s.abs() < at(1.0, 0.6).yaw_rate_rad_s);
        assert!(at(1.0, -0.6).yaw_rate_rad_s < -0.5, "{} Hz turns right: {:?}", map.cpg_freq, at(1.0, -0.6));
    }
    // The higher CPG frequency walks faster (notes: 12 Hz tops out near 2 cm/s).
    assert!(cal.envelopes[1].max_speed_cm_s > cal.envelopes[0].max_speed_cm_s, "{:?}", cal.envelopes);
    // The stage's choice is the library's; the grid is the paper's scaled per axis and lies
    // inside the chosen envelope.
    assert_eq!(Calibration::choose(cal.maps.clone(), &cal.paper_grid, 0.9, cal.action.clone()).unwrap(), cal);
    // The maps were measured with the per-joint gait ranges, recorded for every later stage.
    assert_eq!(cal.action.joint_ranges.len(), 42);
    assert!(cal.action.joint_ranges.iter().all(|r| r[1] - r[0] < 2.0 * std::f64::consts::PI), "{:?}", cal.action.joint_ranges);
    let e = &cal.envelopes[cal.map_index];
    assert_eq!(e.max_yaw_rate_rad_s, e.max_left_yaw_rad_s.min(e.max_right_yaw_rad_s), "{e:?}");
    for (g, p) in cal.grid.iter().zip(&cal.paper_grid) {
        assert_eq!(*g, [p[0] * cal.speed_scale, p[1] * cal.yaw_scale]);
        assert!(g[0] <= e.max_speed_cm_s + 1e-12 && g[1].abs() <= e.max_yaw_rate_rad_s + 1e-12);
    }
    let m: Value = serde_json::from_str(&std::fs::read_to_string(tmp.path().join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["data_source"], "neuromechfly-hybrid-cpg-expert");
    assert_eq!(m["cpg_freq_hz"], json!(cal.cpg_freq));
}

#[test]
fn a_parameter_typo_is_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let mut p = params();
    let v = p.remove("measure_steps").unwrap();
    p.insert("measure_step".into(), v);
    let (o, out) = run(tmp.path(), p);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("measure_step"), "{err}");
    assert!(!out.join(Calibration::FILE).exists());
}
