//! The eyes (crate::vision): each eye sees its own side, a half turn swaps them, the arena and
//! cameras leave the dynamics alone, and the images repeat exactly, in any thread.

use flypipe_sim::vision::{Arena, Eyes, Pillar, VisionConfig};
use flypipe_sim::{Body, Data, FlyConfig, NeuroMechFly, Physics};
use std::path::PathBuf;

fn flygym_data_dir() -> PathBuf {
    flypipe_sim::flygym_data_dir(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")).unwrap()
}

fn pillar(y: f64, rgb: [f64; 3]) -> Pillar {
    Pillar { x: 0.0, y, radius: 3.0, height: 12.0, rgb }
}

/// A red pillar on the left (+y), a blue one on the right.
fn two_pillars() -> NeuroMechFly {
    let arena = Arena { checker_mm: 2.0, pillars: vec![pillar(8.0, [1.0, 0.0, 0.0]), pillar(-8.0, [0.0, 0.0, 1.0])] };
    NeuroMechFly::build(&flygym_data_dir(), &FlyConfig { arena, ..FlyConfig::default() }, &Physics::from_file()).unwrap()
}

fn vision() -> VisionConfig {
    VisionConfig { enabled: true, ..VisionConfig::default() }
}

/// Pixels that are clearly red and clearly blue.
fn red_blue(rgb: &[u8]) -> (usize, usize) {
    let px = rgb.chunks_exact(3);
    let red = px.clone().filter(|p| p[0] > 120 && p[1] < 60 && p[2] < 60).count();
    let blue = px.filter(|p| p[2] > 120 && p[0] < 60 && p[1] < 60).count();
    (red, blue)
}

/// The spawn pose, turned by `yaw` about the vertical, kinematics current.
fn posed(fly: &NeuroMechFly, yaw: f64) -> Data {
    let mut d = fly.spawn();
    let q = fly.layout().free_qpos;
    let (c, s) = ((yaw / 2.0).cos(), (yaw / 2.0).sin());
    d.qpos_mut()[q + 3..q + 7].copy_from_slice(&[c, 0.0, 0.0, s]);
    d.forward();
    d
}

#[test]
fn each_eye_sees_its_side_and_a_half_turn_swaps_them() {
    let fly = two_pillars();
    let mut eyes = Eyes::new(fly.model(), &vision()).unwrap();
    let [left, right] = eyes.rgb(&mut posed(&fly, 0.0)).unwrap();
    let (l, r) = (red_blue(&left), red_blue(&right));
    assert!(l.0 > 10 && l.1 == 0, "left eye facing +x: (red, blue) pixels {l:?}");
    assert!(r.1 > 10 && r.0 == 0, "right eye facing +x: (red, blue) pixels {r:?}");
    let [left, right] = eyes.rgb(&mut posed(&fly, std::f64::consts::PI)).unwrap();
    let (l, r) = (red_blue(&left), red_blue(&right));
    assert!(l.1 > 10 && l.0 == 0, "left eye after a half turn: (red, blue) pixels {l:?}");
    assert!(r.0 > 10 && r.1 == 0, "right eye after a half turn: (red, blue) pixels {r:?}");
    // The observation: 2 x 16 x 16 grays in [0, 1], not constant.
    let mut obs = vec![0f32; vision().obs_len()];
    eyes.observe(&mut posed(&fly, 0.0), &mut obs).unwrap();
    assert_eq!(obs.len(), 512);
    assert!(obs.iter().all(|g| (0.0..=1.0).contains(g)));
    let (lo, hi) = obs.iter().fold((1f32, 0f32), |(a, b), &g| (a.min(g), b.max(g)));
    assert!(hi - lo > 0.2, "the eye images are nearly flat: {lo}..{hi}");
}

#[test]
fn the_head_is_hidden_from_the_eyes() {
    // flygym's hidden segments sit in a geom group the eyes do not draw; drawing it changes the
    // image (the front coxae and the head's edge come into view).
    let fly = NeuroMechFly::build(&flygym_data_dir(), &FlyConfig::default(), &Physics::from_file()).unwrap();
    let m = fly.model();
    for g in flypipe_sim::vision::HIDDEN_SEGMENTS {
        let id = m.name_to_id(flypipe_sim::mujoco_rs::prelude::MjtObjBase::mjOBJ_GEOM, g).unwrap();
        assert_eq!(m.geom_group()[id] as usize, flypipe_sim::vision::HIDDEN_GROUP, "geom {g}");
    }
    let mut d = posed(&fly, 0.0);
    let hidden = Eyes::new(m, &vision()).unwrap().rgb(&mut d).unwrap();
    let mut shown = Eyes::new(m, &vision()).unwrap();
    shown.show_hidden_group(true);
    let drawn = shown.rgb(&mut d).unwrap();
    assert_ne!(hidden, drawn, "drawing the hidden segments changed nothing");
}

#[test]
fn arena_and_cameras_leave_the_dynamics_alone() {
    let run = |arena: Arena| {
        let fly = NeuroMechFly::build(&flygym_data_dir(), &FlyConfig { arena, ..FlyConfig::default() }, &Physics::from_file()).unwrap();
        let l = fly.layout().clone();
        let mut d = fly.spawn();
        for (i, &a) in l.joint_actuator.iter().enumerate() {
            d.ctrl_mut()[a] = l.init_pose[i] + 0.2 * (i as f64).sin();
        }
        for _ in 0..1500 {
            d.step();
        }
        d.qpos().to_vec()
    };
    assert_eq!(run(Arena::plain()), run(Arena::default()), "the arena changed the physics");
}

#[test]
fn images_repeat_exactly_in_any_thread() {
    let fly = two_pillars();
    let here = Eyes::new(fly.model(), &vision()).unwrap().rgb(&mut posed(&fly, 0.7)).unwrap();
    let again = Eyes::new(fly.model(), &vision()).unwrap().rgb(&mut posed(&fly, 0.7)).unwrap();
    assert_eq!(here, again);
    let threads: Vec<[Vec<u8>; 2]> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..2).map(|_| s.spawn(|| Eyes::new(fly.model(), &vision()).unwrap().rgb(&mut posed(&fly, 0.7)).unwrap())).collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for t in threads {
        assert_eq!(t, here, "another thread rendered other bytes");
    }
}
