//! PCA over channels: planted direction, sign convention, degenerate and bad input.

mod common;

use common::noise;
use flypipe_repr::eigen::{self, fix_sign};
use flypipe_repr::pca;
use flypipe_repr::rng::SplitMix64;

const C: usize = 6;
/// The planted axis (not unit; normalised in `unit`). Its largest entry (channel 1) is negative,
/// so the sign rule must flip the eigenvector the solver returns for it.
const AXIS: [f64; C] = [0.1, -0.7, 0.3, 0.5, -0.2, 0.33];

fn unit() -> Vec<f64> {
    let n = AXIS.iter().map(|x| x * x).sum::<f64>().sqrt();
    AXIS.iter().map(|x| x / n).collect()
}

/// `samples` points `a_s u + offset + eps` with `a_s` uniform in [-1, 1) and `eps` uniform noise of
/// amplitude `noise_amp` per channel.
fn planted(samples: usize, noise_amp: f64, seed: u64) -> Vec<f32> {
    let u = unit();
    let mut rng = SplitMix64::new(seed);
    let mut x = Vec::with_capacity(samples * C);
    for _ in 0..samples {
        let a = noise(&mut rng);
        for (k, uk) in u.iter().enumerate() {
            x.push((a * uk + 0.25 * k as f64 + noise_amp * noise(&mut rng)) as f32);
        }
    }
    x
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Covariance computed independently of the crate (plain f64 loops), for the raw eigenvector.
fn covariance(x: &[f32], c: usize) -> Vec<f64> {
    let s = x.len() / c;
    let mut m = vec![0.0; c];
    for r in x.chunks(c) {
        for k in 0..c {
            m[k] += r[k] as f64 / s as f64;
        }
    }
    let mut a = vec![0.0; c * c];
    for r in x.chunks(c) {
        for i in 0..c {
            for j in 0..c {
                a[i * c + j] += (r[i] as f64 - m[i]) * (r[j] as f64 - m[j]) / s as f64;
            }
        }
    }
    a
}

#[test]
fn recovers_planted_direction() {
    let x = planted(20_000, 0.02, 1);
    let fit = pca::fit(&x, 20_000, C).unwrap();
    let u = unit();
    let align = dot(&fit.component, &u);
    assert!(align.abs() > 0.99, "|loading . u| = {}", align.abs());
    // Sign rule: the largest-magnitude loading (channel 1, negative in AXIS) is positive.
    let big = (0..C).max_by(|&a, &b| fit.component[a].abs().total_cmp(&fit.component[b].abs())).unwrap();
    assert_eq!(big, 1);
    assert!(fit.component[1] > 0.0);
    assert!(align < 0.0, "the sign rule flipped the planted axis");
    assert!((dot(&fit.component, &fit.component) - 1.0).abs() < 1e-12);
    assert!(fit.explained_variance_ratio > 0.99 && fit.explained_variance_ratio <= 1.0, "{}", fit.explained_variance_ratio);
    for (k, m) in fit.mean.iter().enumerate() {
        assert!((m - 0.25 * k as f64).abs() < 0.02, "mean[{k}] = {m}");
    }
    // Scores: the planted coefficient, up to the flipped sign.
    let scores = fit.project(&x);
    assert_eq!(scores.len(), 20_000);
    let mut rng = SplitMix64::new(1);
    for &y in scores.iter().take(100) {
        let a = noise(&mut rng);
        for _ in 0..C {
            noise(&mut rng);
        }
        assert!((y as f64 + a).abs() < 0.06, "score {y} vs planted {}", -a);
    }
}

#[test]
fn explained_variance_of_isotropic_noise_is_low() {
    let mut rng = SplitMix64::new(5);
    let x: Vec<f32> = (0..50_000 * C).map(|_| noise(&mut rng) as f32).collect();
    let fit = pca::fit(&x, 50_000, C).unwrap();
    assert!(fit.explained_variance_ratio < 1.5 / C as f64, "{}", fit.explained_variance_ratio);
    assert!(fit.explained_variance_ratio >= 1.0 / C as f64 - 1e-12);
}

#[test]
fn sign_stable_when_a_channel_negation_flips_the_raw_eigenvector() {
    let x = planted(5_000, 0.05, 2);
    // Negate channel 0 (not the largest loading): the true axis changes only in entry 0 and the
    // scores are unchanged, but the solver's raw eigenvector comes back with the opposite sign.
    let y: Vec<f32> = x.chunks(C).flat_map(|r| r.iter().enumerate().map(|(k, &v)| if k == 0 { -v } else { v })).collect();
    let (_, ux) = eigen::symmetric(&covariance(&x, C), C).unwrap();
    let (_, uy) = eigen::symmetric(&covariance(&y, C), C).unwrap();
    let mut raw_x = eigen::column(&ux, C - 1);
    let mut raw_y = eigen::column(&uy, C - 1);
    raw_y[0] = -raw_y[0];
    assert!(dot(&raw_x, &raw_y) < -0.999, "premise: the raw eigenvector does not flip here");

    let (sx, fx) = pca::reduce(&x, 5_000, C).unwrap();
    let (sy, fy) = pca::reduce(&y, 5_000, C).unwrap();
    assert!((fx.component[0] + fy.component[0]).abs() < 1e-9);
    for k in 1..C {
        assert!((fx.component[k] - fy.component[k]).abs() < 1e-9, "loading {k}");
    }
    let worst = sx.iter().zip(&sy).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "scores differ by {worst}");
    // Without the sign rule the two fits would give opposite scores.
    fix_sign(&mut raw_x);
    fix_sign(&mut raw_y);
    assert!(dot(&raw_x, &raw_y) > 0.999);
}

#[test]
fn negated_input_keeps_the_loading_and_negates_the_scores_exactly() {
    let x = planted(3_000, 0.05, 3);
    let neg: Vec<f32> = x.iter().map(|v| -v).collect();
    let (sx, fx) = pca::reduce(&x, 3_000, C).unwrap();
    let (sn, fneg) = pca::reduce(&neg, 3_000, C).unwrap();
    assert_eq!(fx.component, fneg.component);
    assert_eq!(fx.explained_variance_ratio, fneg.explained_variance_ratio);
    let negated: Vec<f32> = sx.iter().map(|v| -v).collect();
    assert_eq!(sn, negated);
}

#[test]
fn fix_sign_rule() {
    let mut a = vec![0.3, -0.9, 0.2];
    let mut b: Vec<f64> = a.iter().map(|v: &f64| -v).collect();
    fix_sign(&mut a);
    fix_sign(&mut b);
    assert_eq!(a, vec![-0.3, 0.9, -0.2]);
    assert_eq!(a, b);
    // Tie in |entry|: the lowest index decides.
    let mut t = vec![0.1, -0.5, 0.5];
    fix_sign(&mut t);
    assert_eq!(t, vec![-0.1, 0.5, -0.5]);
    let mut z = vec![0.0, 0.0];
    fix_sign(&mut z);
    assert_eq!(z, vec![0.0, 0.0]);
}

#[test]
fn constant_input_gives_zero_scores_and_zero_ratio() {
    let x = vec![1.5f32; 100 * C];
    let (s, fit) = pca::reduce(&x, 100, C).unwrap();
    assert!(s.iter().all(|&v| v == 0.0));
    assert_eq!(fit.explained_variance_ratio, 0.0);
}

#[test]
fn covariance_is_independent_of_the_block_boundary() {
    // More samples than one block: the result must still match an independent computation.
    let samples = pca::BLOCK * 2 + 17;
    let x = planted(samples, 0.1, 4);
    let fit = pca::fit(&x, samples, C).unwrap();
    let (values, vectors) = eigen::symmetric(&covariance(&x, C), C).unwrap();
    let mut top = eigen::column(&vectors, C - 1);
    fix_sign(&mut top);
    for (a, b) in top.iter().zip(&fit.component) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
    let cov = covariance(&x, C);
    let trace: f64 = (0..C).map(|i| cov[i * C + i]).sum();
    assert!((values[C - 1] / trace - fit.explained_variance_ratio).abs() < 1e-9);
}

#[test]
fn bad_input_names_the_argument() {
    let e = pca::fit(&[0.0; 10], 3, 3).unwrap_err().to_string();
    assert!(e.contains("states") && e.contains("10"), "{e}");
    let e = pca::fit(&[0.0, f32::NAN, 0.0, 0.0], 2, 2).unwrap_err().to_string();
    assert!(e.contains("sample 0, channel 1") && e.contains("not finite"), "{e}");
    let e = pca::fit(&[], 0, 0).unwrap_err().to_string();
    assert!(e.contains("c must be > 0"), "{e}");
}
