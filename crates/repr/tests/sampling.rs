//! Stratified downsampling: caps, seeding, class order, uniformity.

mod common;

use flypipe_repr::rng::SplitMix64;
use flypipe_repr::sampling::{self, paper_caps, stratified, NONE_LABEL, PAPER_ORDER};
use std::collections::{BTreeMap, BTreeSet};

/// Labels in a shuffled order: optic 3000, central 500, sensory 100, motor 106, endocrine 30,
/// `zeta_extra` 300, empty 5, `alpha_extra` 7.
fn labels() -> Vec<String> {
    let counts = [
        ("optic", 3000),
        ("central", 500),
        ("sensory", 100),
        ("motor", 106),
        ("endocrine", 30),
        ("zeta_extra", 300),
        ("", 5),
        ("alpha_extra", 7),
    ];
    let flat: Vec<String> = counts.iter().flat_map(|&(k, m)| std::iter::repeat_n(k.to_string(), m)).collect();
    common::shuffled(flat.len(), 11).into_iter().map(|i| flat[i].clone()).collect()
}

#[test]
fn caps_respected_small_classes_kept_and_order_fixed() {
    let l = labels();
    let out = stratified(&l, &paper_caps(), 120, 0);
    let names: Vec<&str> = out.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["sensory", "optic", "central", "motor", "endocrine", NONE_LABEL, "alpha_extra", "zeta_extra"]);
    let want = [(100, 100), (1500, 3000), (400, 500), (100, 106), (30, 30), (5, 5), (7, 7), (120, 300)];
    for (c, (len, total)) in out.iter().zip(want) {
        assert_eq!((c.indices.len(), c.total), (len, total), "{}", c.name);
        assert!(c.indices.windows(2).all(|w| w[0] < w[1]), "{} not ascending / unique", c.name);
        assert!(c.indices.iter().all(|&i| sampling::class_name(&l[i]) == c.name));
    }
    // A class at or under its cap keeps every member.
    for c in out.iter().filter(|c| ["sensory", "endocrine", NONE_LABEL, "alpha_extra"].contains(&c.name.as_str())) {
        let all: Vec<usize> = (0..l.len()).filter(|&i| sampling::class_name(&l[i]) == c.name).collect();
        assert_eq!(c.indices, all);
    }
}

#[test]
fn seeded() {
    let l = labels();
    let a = stratified(&l, &paper_caps(), 120, 42);
    let b = stratified(&l, &paper_caps(), 120, 42);
    let c = stratified(&l, &paper_caps(), 120, 43);
    assert_eq!(a, b);
    let optic = |s: &[sampling::ClassSample]| s.iter().find(|c| c.name == "optic").unwrap().indices.clone();
    assert_ne!(optic(&a), optic(&c));
    let central = |s: &[sampling::ClassSample]| s.iter().find(|c| c.name == "central").unwrap().indices.clone();
    assert_ne!(central(&a), central(&c));
}

#[test]
fn a_class_sample_does_not_depend_on_other_classes() {
    let l = labels();
    let only_optic: Vec<String> = l.iter().map(|s| if s == "optic" { s.clone() } else { "central".into() }).collect();
    let mut caps = paper_caps();
    let a = stratified(&l, &caps, 120, 5);
    caps.insert("central".into(), 1);
    let b = stratified(&only_optic, &caps, 120, 5);
    let optic = |s: &[sampling::ClassSample]| s.iter().find(|c| c.name == "optic").unwrap().indices.clone();
    assert_eq!(optic(&a), optic(&b));
}

#[test]
fn zero_cap_omits_a_class_and_default_cap_applies_to_unlisted() {
    let l = labels();
    let mut caps = BTreeMap::new();
    caps.insert("optic".to_string(), 0);
    let out = stratified(&l, &caps, 50, 0);
    assert!(out.iter().all(|c| c.name != "optic"));
    for c in &out {
        assert_eq!(c.indices.len(), c.total.min(50), "{}", c.name);
    }
}

#[test]
fn choice_is_uniform_without_replacement() {
    let members: Vec<usize> = (100..110).collect();
    let mut counts = [0usize; 10];
    for seed in 0..3000 {
        let pick = sampling::choose(&members, 3, &mut SplitMix64::new(seed));
        assert_eq!(pick.len(), 3);
        assert_eq!(pick.iter().collect::<BTreeSet<_>>().len(), 3);
        for p in pick {
            counts[p - 100] += 1;
        }
    }
    // Each member expected 900 times; binomial sd ~25.
    assert!(counts.iter().all(|&k| (775..=1025).contains(&k)), "{counts:?}");
}

#[test]
fn paper_tables_agree() {
    let caps = paper_caps();
    assert_eq!(caps.len(), 9);
    for name in PAPER_ORDER {
        assert!(caps.contains_key(name), "{name}");
    }
    assert_eq!(caps["optic"], 1500);
    assert_eq!(caps["endocrine"], 60);
}
