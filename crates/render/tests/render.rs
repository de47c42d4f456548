//! The body rendered offscreen: a pose is drawn (not a blank frame), the same pose gives the same
//! bytes, another pose gives others, and a wrong-sized pose is an error.

use flypipe_render::{Camera, Snapshotter};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::path::PathBuf;

#[test]
fn frames_show_the_fly_and_repeat_exactly() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let fly = NeuroMechFly::build(&flypipe_sim::flygym_data_dir(&root).unwrap(), &FlyConfig::default(), &Physics::fast()).unwrap();
    let data = fly.spawn();
    let qpos = data.qpos().to_vec();
    let thorax = data.site_xpos()[fly.layout().thorax_site];
    let cam = Camera { distance: 6.0, azimuth_deg: 120.0, elevation_deg: -25.0 };
    let mut s = Snapshotter::new(fly.model(), 160, 120).unwrap();
    let a = s.frame(&qpos, thorax, 0.0, &cam).unwrap();
    let b = s.frame(&qpos, thorax, 0.0, &cam).unwrap();
    assert_eq!((a.width, a.height, a.rgb.len()), (160, 120, 160 * 120 * 3));
    assert!(a == b, "the same pose and camera must give the same pixels");
    let cov = a.fly_coverage;
    println!("fly coverage {cov:.3}");
    assert!(cov > 0.05, "the fly should fill part of the frame, coverage {cov}");
    // Looking away from the fly (the look-at point 50 mm off): no fly in the frame.
    let away = s.frame(&qpos, [thorax[0] + 50.0, thorax[1], thorax[2]], 0.0, &cam).unwrap();
    assert_eq!(away.fly_coverage, 0.0, "a frame without the fly");
    // The coxa of the left front leg moved by 0.5 rad: other pixels.
    let mut moved = qpos.clone();
    moved[fly.layout().joint_qpos[0]] += 0.5;
    let c = s.frame(&moved, thorax, 0.0, &cam).unwrap();
    assert!(c != a, "a different pose must look different");
    // Another view of the same pose: other pixels.
    assert!(s.frame(&qpos, thorax, 1.0, &cam).unwrap() != a);
    assert!(s.frame(&qpos[1..], thorax, 0.0, &cam).unwrap_err().to_string().contains("nq"));
    let dir = tempfile_dir();
    let p = dir.join("f.png");
    a.write_png(&p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    a.write_png(&p).unwrap();
    assert_eq!(std::fs::read(&p).unwrap(), bytes, "PNG bytes repeat");
}

fn tempfile_dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("flypipe-render-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The flight body in the air (issue 38, paper Fig. 5b): a strip of an expert flight shows the
/// fly in every frame, the wing beat moves the pixels between moments, a moment after the
/// episode's last step has no frame, and a short episode is not counted as surviving.
#[test]
fn a_flight_strip_shows_the_flying_fly_and_marks_the_end() {
    use flypipe_render::strip;
    use flypipe_sim::flight::body::{FlightBody, FlightConfig};
    use flypipe_sim::flight::controller::Gains;
    use flypipe_sim::flight::episode::{Drive, FlightEpisode};
    use flypipe_sim::flight::task::{FlightCommand, FlightTask};
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let body = FlightBody::build(&flypipe_sim::flygym_data_dir(&root).unwrap(), &FlightConfig::default()).unwrap();
    let task = FlightTask { duration: 0.01, ..FlightTask::default() };
    let mut ep = FlightEpisode::new(&body, &Gains::default(), &task, FlightCommand { speed: 200.0, yaw_rate: 0.0 }, 3).unwrap();
    while !ep.done() {
        ep.step(Drive::Expert).unwrap();
    }
    let qpos: Vec<Vec<f64>> = ep.poses.chunks(ep.nq()).map(<[f64]>::to_vec).collect();
    let com: Vec<[f64; 3]> = ep.trace.iter().map(|p| p.com).collect();
    assert_eq!(qpos.len(), 50);
    let poses = strip::Poses { qpos: &qpos, lookat: &com, heading: ep.trace[0].ref_heading };
    let mut snap = Snapshotter::new(&body.model, 160, 120).unwrap();
    let dir = tempfile_dir().join("flight");
    std::fs::create_dir_all(dir.join("frames")).unwrap();
    let cam = Camera { distance: 6.5, azimuth_deg: 90.0, elevation_deg: -15.0 };
    // Steps 0 and 11 are half a wing beat apart (218 Hz at 0.2 ms per step); 60 is past the end.
    let s = strip::render(&mut snap, &dir, "expert", "Expert", "expert", "flight", &poses, &[0, 11, 60], 100, 0.2, &cam).unwrap();
    assert!(!s.survived && s.steps_run == 50, "50 of 100 steps is not surviving");
    assert!(s.frames[2].ended && s.frames[2].file.is_none(), "{:?}", s.frames[2]);
    for f in &s.frames[..2] {
        assert!(f.fly_coverage.unwrap() > 0.03, "a frame without the fly: {f:?}");
    }
    let bytes = |k: usize| std::fs::read(dir.join(s.frames[k].file.as_ref().unwrap())).unwrap();
    assert_ne!(bytes(0), bytes(1), "the wings beat between the two moments");
    assert!((s.frames[1].t_ms - 2.4).abs() < 1e-12, "t = (step + 1) x dt: {}", s.frames[1].t_ms);
}
