//! flygym's behaviour data read from Rust, the preprogrammed steps, and the expert's tripod gait.

use flypipe_sim::expert::ExpertConfig;
use flypipe_sim::rollout::{run_episode, Drive, EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{wrap, Command, WalkConfig};
use flypipe_sim::{pickle, FlyConfig, NeuroMechFly, Physics};
use std::f64::consts::PI;
use std::path::PathBuf;

fn flygym_data_dir() -> PathBuf {
    flypipe_sim::flygym_data_dir(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")).unwrap()
}

#[test]
fn reads_the_real_pickles() {
    let d = flygym_data_dir();
    let v = pickle::read_file(&d.join("behavior/210902_pr_fly1.pkl")).unwrap();
    assert_eq!(v.req("meta").unwrap().req("timestep").unwrap().as_f64().unwrap(), 0.0005);
    let joints: Vec<&str> = v.keys().into_iter().filter(|k| k.starts_with("joint_")).collect();
    assert_eq!(joints.len(), 42);
    for k in joints {
        let xs = v.req(k).unwrap().as_f64_vec().unwrap();
        assert_eq!(xs.len(), 2000, "{k}");
        assert!(xs.iter().all(|x| x.is_finite() && x.abs() < 2.0 * PI), "{k}");
    }
    let s = pickle::read_file(&d.join("behavior/single_steps_untethered.pkl")).unwrap();
    assert_eq!(s.req("meta").unwrap().req("timestep").unwrap().as_f64().unwrap(), 0.003);
    let a = s.req("joint_LFCoxa").unwrap().as_f64_vec().unwrap();
    assert_eq!(a.len(), 45);
    let st = s.req("swing_stance_time").unwrap().req("stance").unwrap();
    assert!((st.req("LF").unwrap().as_f64().unwrap() - 0.051).abs() < 1e-12);
    // A wrong type is an error, not a panic.
    assert!(s.req("meta").unwrap().as_f64_vec().is_err());
}

#[test]
fn preprogrammed_steps_match_the_data() {
    let d = flygym_data_dir();
    let steps = PreprogrammedSteps::load(&d).unwrap();
    assert!((steps.duration - 0.135).abs() < 1e-12);
    let ends: Vec<f64> = steps.swing_period.iter().map(|p| p.1).collect();
    for (e, want) in ends.iter().zip([2.374, 2.234, 1.955, 2.374, 2.234, 1.955]) {
        assert!((e - want).abs() < 1e-3, "swing end {e} vs {want}");
    }
    // The spline interpolates the samples at linspace(0, 2 pi, 45) with magnitude 1.
    let s = pickle::read_file(&d.join("behavior/single_steps_untethered.pkl")).unwrap();
    let y = s.req("joint_RHFemur").unwrap().as_f64_vec().unwrap();
    for k in [0, 7, 22, 44] {
        let th = 2.0 * PI * k as f64 / 44.0;
        let q = steps.joint_angles(5, th, 1.0)[3];
        assert!((q - y[k]).abs() < 1e-9, "sample {k}: {q} vs {}", y[k]);
    }
    // Magnitude 0 is the neutral pose = psi(pi).
    assert_eq!(steps.joint_angles(0, 1.0, 0.0), steps.neutral[0]);
}

/// Per-leg step phase estimated from the recorded joint angles alone: the phase of the nearest
/// point on the leg's own preprogrammed step curve.
fn phase_from_angles(steps: &PreprogrammedSteps, leg: usize, q: &[f64]) -> f64 {
    let mut best = (f64::INFINITY, 0.0);
    for k in 0..360 {
        let th = 2.0 * PI * k as f64 / 360.0;
        let p = steps.joint_angles(leg, th, 1.0);
        let e: f64 = (0..7).map(|d| (p[d] - q[leg * 7 + d]).powi(2)).sum();
        if e < best.0 {
            best = (e, th);
        }
    }
    best.1
}

#[test]
fn expert_walks_in_a_tripod_gait() {
    tripod_gait(&Physics::from_file());
}

/// The faster physics setting changes the expert's gait by less than the stated tolerances:
/// forward speed within 10%, yaw rate within 0.5 rad/s (straight and turning drives), and the
/// tripod test passes.
#[test]
fn fast_physics_keeps_the_gait() {
    let d = flygym_data_dir();
    let steps = PreprogrammedSteps::load(&d).unwrap();
    let walk = WalkConfig { episode_steps: 150, max_distance: f64::INFINITY, ..WalkConfig::default() };
    let mut res = vec![];
    for ph in [Physics::from_file(), Physics::fast()] {
        let fly = NeuroMechFly::build(&d, &FlyConfig::default(), &ph).unwrap();
        for drive in [[1.0, 1.0], [1.2, 0.4]] {
            let r = run_episode(&fly, &steps, &walk, &ExpertConfig::default(), &EpisodeConfig::default(), Command { v: 0.0, psi: 0.0 }, Drive::Fixed(drive), StartKind::Walking, 5);
            assert!(r.metrics.success, "{:?}", r.metrics);
            res.push((r.metrics.forward_speed_cm_s, r.metrics.yaw_rate_rad_s));
        }
    }
    for k in 0..2 {
        let (f, q) = (res[k], res[k + 2]);
        println!("file {f:?} fast {q:?}");
        assert!((f.0 - q.0).abs() <= 0.1 * f.0.abs(), "speed {f:?} vs {q:?}");
        assert!((f.1 - q.1).abs() <= 0.5, "yaw rate {f:?} vs {q:?}");
    }
    tripod_gait(&Physics::fast());
}

fn tripod_gait(physics: &Physics) {
    let d = flygym_data_dir();
    let fly = NeuroMechFly::build(&d, &FlyConfig::default(), physics).unwrap();
    let steps = PreprogrammedSteps::load(&d).unwrap();
    let walk = WalkConfig { episode_steps: 150, max_distance: 1e9, ..WalkConfig::default() };
    let rec = run_episode(
        &fly, &steps, &walk, &ExpertConfig::default(), &EpisodeConfig::default(),
        Command { v: 15.0, psi: 0.0 }, Drive::Fixed([1.0, 1.0]), StartKind::Rest, 7,
    );
    assert!(rec.metrics.success, "{:?}", rec.metrics);
    assert!(rec.metrics.forward_speed_cm_s > 0.5, "{:?}", rec.metrics);
    // Skip the first 50 steps (0.1 s: the CPG magnitudes converge and the phases lock).
    let mut swing_agree = [0usize; 6];
    let mut n = 0;
    let mut circ = [[0.0f64; 2]; 6];
    for q in &rec.joint_angles[50..] {
        let ph: Vec<f64> = (0..6).map(|leg| phase_from_angles(&steps, leg, q)).collect();
        let sw: Vec<bool> = (0..6).map(|leg| ph[leg] < steps.swing_period[leg].1).collect();
        // Pairs relative to LF: LM, LH, RF, RM, RH.
        for leg in 1..6 {
            if sw[leg] == sw[0] {
                swing_agree[leg] += 1;
            }
            let dphi = wrap(ph[leg] - ph[0]);
            circ[leg][0] += dphi.cos();
            circ[leg][1] += dphi.sin();
        }
        n += 1;
    }
    let frac: Vec<f64> = swing_agree.iter().map(|&c| c as f64 / n as f64).collect();
    let mean_dphi: Vec<f64> = circ.iter().map(|c| c[1].atan2(c[0])).collect();
    println!("swing agreement with LF (LM, LH, RF, RM, RH): {:?}", &frac[1..]);
    println!("mean phase difference to LF: {:?}", &mean_dphi[1..]);
    // LF, RM, LH in phase; LM, RF, RH in anti-phase.
    for leg in [2, 4] {
        assert!(frac[leg] > 0.7, "leg {leg} swings with LF only {:.2} of the time", frac[leg]);
        assert!(mean_dphi[leg].abs() < 0.6, "leg {leg} phase difference {}", mean_dphi[leg]);
    }
    for leg in [1, 3, 5] {
        assert!(frac[leg] < 0.3, "leg {leg} swings with LF {:.2} of the time", frac[leg]);
        assert!(mean_dphi[leg].abs() > PI - 0.6, "leg {leg} phase difference {}", mean_dphi[leg]);
    }
}
