//! Percentiles (numpy's linear method) and clip + min-max.

mod common;

use flypipe_repr::normalise::{clip_min_max, percentile, percentiles};
use flypipe_repr::rng::SplitMix64;

#[test]
fn percentile_matches_hand_computed_values() {
    // Sorted: 15 20 35 40 50 (n = 5, position h = 4 p / 100).
    let v = [40.0f32, 15.0, 50.0, 35.0, 20.0];
    let cases = [
        (0.0, 15.0),
        (5.0, 16.0),   // h = 0.2: 15 + 0.2 * 5
        (40.0, 29.0),  // h = 1.6: 20 + 0.6 * 15
        (50.0, 35.0),  // h = 2
        (95.0, 48.0),  // h = 3.8: 40 + 0.8 * 10
        (100.0, 50.0),
    ];
    for (p, want) in cases {
        let got = percentile(&v, p).unwrap();
        assert!((got - want).abs() < 1e-12, "p{p}: {got} != {want}");
    }
    assert_eq!(percentile(&[7.0], 33.0).unwrap(), 7.0);
}

#[test]
fn percentiles_match_a_full_sort() {
    let mut rng = SplitMix64::new(9);
    let v: Vec<f32> = (0..1001).map(|_| (rng.uniform() * 10.0 - 3.0) as f32).collect();
    let mut sorted = v.clone();
    sorted.sort_by(f32::total_cmp);
    for p in [0.0f64, 0.1, 5.0, 33.3, 50.0, 95.0, 99.99, 100.0] {
        let h = 1000.0 * p / 100.0;
        let lo = h.floor() as usize;
        let hi = (lo + 1).min(1000);
        let want = sorted[lo] as f64 + (h - lo as f64) * (sorted[hi] as f64 - sorted[lo] as f64);
        let [got] = percentiles(&v, [p]).unwrap();
        assert!((got - want).abs() < 1e-9, "p{p}: {got} != {want}");
    }
}

#[test]
fn output_in_unit_interval_with_both_ends_attained() {
    let mut rng = SplitMix64::new(2);
    let orig: Vec<f32> = (0..10_000).map(|_| (rng.uniform().powi(3) * 100.0 - 20.0) as f32).collect();
    let mut v = orig.clone();
    let clip = clip_min_max(&mut v, 5.0, 95.0).unwrap();
    assert_eq!(clip.low, percentile(&orig, 5.0).unwrap());
    assert_eq!(clip.high, percentile(&orig, 95.0).unwrap());
    assert!(v.iter().all(|&x| (0.0..=1.0).contains(&x)));
    assert!(v.contains(&0.0) && v.contains(&1.0));
    for (&o, &y) in orig.iter().zip(&v) {
        if (o as f64) <= clip.low {
            assert_eq!(y, 0.0);
        } else if (o as f64) >= clip.high {
            assert_eq!(y, 1.0);
        } else {
            let want = (o as f64 - clip.low) / (clip.high - clip.low);
            assert!((y as f64 - want).abs() < 1e-6);
        }
    }
    // About 5 % of the values sit at each end.
    let zeros = v.iter().filter(|&&x| x == 0.0).count();
    let ones = v.iter().filter(|&&x| x == 1.0).count();
    assert!((450..=550).contains(&zeros) && (450..=550).contains(&ones), "{zeros} {ones}");
}

#[test]
fn full_range_is_plain_min_max() {
    let mut v = vec![2.0f32, 4.0, 3.0, 6.0];
    clip_min_max(&mut v, 0.0, 100.0).unwrap();
    assert_eq!(v, vec![0.0, 0.5, 0.25, 1.0]);
}

#[test]
fn constant_input_maps_to_zeros() {
    let mut v = vec![3.25f32; 50];
    let clip = clip_min_max(&mut v, 5.0, 95.0).unwrap();
    assert_eq!(clip.low, clip.high);
    assert!(v.iter().all(|&x| x == 0.0));
}

#[test]
fn bad_input_is_refused() {
    let e = percentile(&[], 5.0).unwrap_err().to_string();
    assert!(e.contains("empty"), "{e}");
    let e = percentile(&[1.0, f32::INFINITY], 5.0).unwrap_err().to_string();
    assert!(e.contains("index 1") && e.contains("not finite"), "{e}");
    let e = percentile(&[1.0], 101.0).unwrap_err().to_string();
    assert!(e.contains("101"), "{e}");
    let e = clip_min_max(&mut [1.0, 2.0], 60.0, 40.0).unwrap_err().to_string();
    assert!(e.contains("low 60 > high 40"), "{e}");
}
