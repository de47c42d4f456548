//! The NeuroMechFly body as flygym sets it up: compiled counts, and standing still.

use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::path::PathBuf;

fn flygym_data_dir() -> PathBuf {
    flypipe_sim::flygym_data_dir(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")).unwrap()
}

#[test]
fn compiled_counts_match_flygym() {
    let fly = NeuroMechFly::build(&flygym_data_dir(), &FlyConfig::default(), &Physics::from_file()).unwrap();
    let m = fly.model();
    let counts = (m.nbody(), m.njnt(), m.nq(), m.nv(), m.ngeom(), m.nu(), m.ffi().npair);
    // Notes (stack.md): nbody 57, njnt 88, nq 94, nv 93, ngeom 70, nu 48, 2220 contact pairs;
    // plus the arena's pillars (visual geoms of the world) and the two eye cameras.
    let pillars = FlyConfig::default().arena.pillars.len() as i64;
    assert_eq!(counts, (57, 88, 94, 93, 70 + pillars, 48, 2220));
    assert_eq!(m.ffi().ncam, 2);
    let l = fly.layout();
    assert_eq!((l.n_joints(), l.n_adhesion()), (42, 6));
    // Options from the file.
    let o = m.opt();
    assert_eq!((o.timestep, o.iterations, o.noslip_iterations), (1e-4, 1000, 100));
    // Without adhesion: 42 actuators.
    let cfg = FlyConfig { enable_adhesion: false, ..FlyConfig::default() };
    let fly = NeuroMechFly::build(&flygym_data_dir(), &cfg, &Physics::from_file()).unwrap();
    assert_eq!(fly.model().nu(), 42);
}

#[test]
fn stands_still_for_one_second() {
    let fly = NeuroMechFly::build(&flygym_data_dir(), &FlyConfig::default(), &Physics::from_file()).unwrap();
    let l = fly.layout().clone();
    let mut d = fly.spawn();
    // Hold the neutral pose of the preprogrammed steps (as the stack test in stack.md did).
    let neutral = flypipe_sim::steps::PreprogrammedSteps::load(&flygym_data_dir()).unwrap().neutral_pose();
    for (i, &a) in l.joint_actuator.iter().enumerate() {
        d.ctrl_mut()[a] = neutral[i];
    }
    // Settle 0.2 s, then measure drift over 1 s.
    for _ in 0..2000 {
        d.step();
    }
    let th0 = d.site_xpos()[l.thorax_site];
    for _ in 0..10000 {
        d.step();
    }
    let th1 = d.site_xpos()[l.thorax_site];
    let w: i64 = d.ffi().warning.iter().map(|w| w.number as i64).sum();
    assert_eq!(w, 0, "MuJoCo warnings");
    println!("thorax z {:.4} mm; drift {:?}", th1[2], [th1[0] - th0[0], th1[1] - th0[1], th1[2] - th0[2]]);
    // stack.md: the thorax settles at z ~ 1.03 mm holding the neutral pose.
    assert!((th1[2] - 1.03).abs() < 0.1, "thorax z = {}", th1[2]);
    let drift = ((th1[0] - th0[0]).powi(2) + (th1[1] - th0[1]).powi(2) + (th1[2] - th0[2]).powi(2)).sqrt();
    assert!(drift < 0.05, "thorax drifted {drift} mm in 1 s");
    // Upright: body z axis up.
    let xm = d.site_xmat()[l.thorax_site];
    assert!(xm[8] > 0.9, "thorax tilted: zz = {}", xm[8]);
    // All six feet on the floor (z within 0.1 mm of the ground).
    for (i, &f) in l.feet.iter().enumerate() {
        assert!(d.xpos()[f][2] < 0.15, "foot {i} at z = {}", d.xpos()[f][2]);
    }
}

/// A fly standing with adhesion on: MuJoCo's raw contact forces carry the adhesion (weight +
/// 6 x 40 on the feet); `leg_contact_forces` removes it, leaving the weight, as with adhesion off.
#[test]
fn leg_contact_forces_remove_the_adhesion_pull() {
    let dir = flygym_data_dir();
    let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::from_file()).unwrap();
    let l = fly.layout().clone();
    let m = fly.model();
    let weight = -m.body_mass().iter().sum::<f64>() * m.opt().gravity[2];
    let neutral = flypipe_sim::steps::PreprogrammedSteps::load(&dir).unwrap().neutral_pose();
    let stand = |adhesion: f64| {
        let mut d = fly.spawn();
        for (i, &a) in l.joint_actuator.iter().enumerate() {
            d.ctrl_mut()[a] = neutral[i];
        }
        for &a in &l.adhesion_actuator {
            d.ctrl_mut()[a] = adhesion;
        }
        for _ in 0..3000 {
            d.step();
        }
        let raw: f64 = l.leg_contact_bodies.iter().flatten().map(|&b| d.cfrc_ext()[b][5]).sum();
        let legs = flypipe_sim::body::leg_contact_forces(m, &d, &l);
        (raw, legs)
    };
    let (raw_off, off) = stand(0.0);
    let (raw_on, on) = stand(1.0);
    let z = |f: &[[f64; 3]; 6]| f.iter().map(|v| v[2]).sum::<f64>();
    println!("weight {weight:.3}; raw z off {raw_off:.3} on {raw_on:.3}; corrected z off {:.3} on {:.3}", z(&off), z(&on));
    assert!((raw_off - weight).abs() < 0.02 * weight, "adhesion off: feet carry the weight");
    assert!((raw_on - weight - 6.0 * 40.0).abs() < 0.05 * weight, "adhesion on: raw forces include 6 x 40");
    assert!((z(&on) - weight).abs() < 0.05 * weight, "corrected forces carry the weight: {}", z(&on));
    assert!((raw_off - z(&off)).abs() < 1e-9, "nothing is removed with adhesion off");
    for leg in 0..6 {
        assert!((on[leg][2] - off[leg][2]).abs() < 0.5 * weight / 6.0 + 0.2, "leg {leg}: {:?} vs {:?}", on[leg], off[leg]);
    }
}
