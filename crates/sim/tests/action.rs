//! The action interface: the gait rule's per-joint ranges hold the preprogrammed step at every
//! CPG magnitude the drive can ask for, and spread it over a large part of [-1, 1] (flygym's
//! [-pi, pi] leaves it a few percent); actions and targets map back and forth.

use flypipe_sim::action::{joint_ranges, to_action, to_target, ActionInterface, ActionRange};
use flypipe_sim::steps::PreprogrammedSteps;
use std::path::PathBuf;

fn steps() -> PreprogrammedSteps {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    PreprogrammedSteps::load(&flypipe_sim::flygym_data_dir(&root).unwrap()).unwrap()
}

/// Per-joint std of the normalised step targets over a cycle at magnitude 1.
fn step_std(steps: &PreprogrammedSteps, ranges: &[[f64; 2]]) -> Vec<f64> {
    let n = 360;
    (0..42)
        .map(|j| {
            let xs: Vec<f64> = (0..n).map(|k| to_action(steps.joint_angles(j / 7, 2.0 * std::f64::consts::PI * k as f64 / n as f64, 1.0)[j % 7], ranges[j])).collect();
            let m = xs.iter().sum::<f64>() / n as f64;
            (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n as f64).sqrt()
        })
        .collect()
}

#[test]
fn gait_ranges_hold_the_step_and_spread_it() {
    let steps = steps();
    let rule = ActionRange::Gait { magnitude: 1.5, margin: 0.25, min_half_width: 0.1 };
    let gait = joint_ranges(&rule, &steps).unwrap();
    let flygym = ActionInterface::flygym(42).joint_ranges;
    assert_eq!(gait.len(), 42);
    for r in &flygym {
        assert_eq!(*r, [-std::f64::consts::PI, std::f64::consts::PI]);
    }
    for (j, r) in gait.iter().enumerate() {
        assert!(r[1] - r[0] >= 0.2 - 1e-12, "joint {j}: {r:?} narrower than 2 x min_half_width");
        for m in [0.0, 0.5, 1.0, 1.5] {
            for k in 0..90 {
                let q = steps.joint_angles(j / 7, 2.0 * std::f64::consts::PI * k as f64 / 90.0, m)[j % 7];
                let a = to_action(q, *r);
                assert!(a.abs() < 1.0, "joint {j}: target {q} at magnitude {m} clips ({a})");
                assert!((to_target(a, *r) - q).abs() < 1e-9, "joint {j}: round trip");
            }
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (g, f) = (median(step_std(&steps, &gait)), median(step_std(&steps, &flygym)));
    println!("median per-joint std of the normalised step: gait {g:.3}, flygym {f:.3}");
    assert!(f < 0.06, "flygym's bound: {f}");
    assert!(g > 4.0 * f && g > 0.2, "gait ranges: {g} vs flygym {f}");
    // Bad rules are refused.
    assert!(joint_ranges(&ActionRange::Gait { magnitude: 0.0, margin: 0.25, min_half_width: 0.1 }, &steps).is_err());
    assert!(flypipe_sim::action::check_ranges(&gait[..41], 42).is_err());
}

/// `unit_scales` is the slope of the action mapping: a step of `h` in a joint's normalised
/// action moves its target by `h x scale` rad, one in an adhesion action its level by
/// `h x 0.5`; joints first, then the adhesion levels.
#[test]
fn unit_scales_are_the_mappings_slope() {
    let steps = steps();
    let action = ActionInterface::new(ActionRange::Gait { magnitude: 1.5, margin: 0.25, min_half_width: 0.1 }, &steps).unwrap();
    let s = action.unit_scales(6);
    assert_eq!(s.len(), 48);
    let h = 0.25;
    for (j, r) in action.joint_ranges.iter().enumerate() {
        let slope = (to_target(0.1 + h, *r) - to_target(0.1, *r)) / h;
        assert!((slope - s[j]).abs() < 1e-12, "joint {j}: slope {slope} vs scale {}", s[j]);
    }
    assert!(s[42..].iter().all(|&x| x == 0.5), "{:?}", &s[42..]);
    assert_eq!(ActionInterface::flygym(42).unit_scales(0), vec![std::f64::consts::PI; 42]);
}
