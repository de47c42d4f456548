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
