//! Stratified random downsampling per super_class (paper App. E, "Stratified downsampling").
//!
//! - Caps: at most `cap` neurons of each class are kept, chosen uniformly without replacement
//!   (a partial Fisher-Yates shuffle driven by [`SplitMix64`]); a class with at most `cap`
//!   neurons keeps all of them. The paper's caps are [`PAPER_CAPS`], under FlyWire's snake_case
//!   `super_class` labels.
//! - Unlisted classes: FAFB v783 has exactly the paper's nine classes (their counts add up to
//!   all 139,255 neurons), so a label outside the cap table only comes from other data (a
//!   relabelled or synthetic table). Such a class is capped at the caller's `default_cap`; a cap
//!   of 0 leaves a class out entirely. An empty label is named `(none)`, as in the connectome
//!   stage's tables.
//! - Randomness: each class draws from its own stream, seeded from `seed` and the class name
//!   ([`class_seed`]), so one class's sample does not depend on which other classes exist or on
//!   their caps.
//! - Output: classes in [`PAPER_ORDER`] (the paper's listing order), then any other labels
//!   alphabetically (byte order); within a class the chosen indices are sorted ascending.

use crate::rng::SplitMix64;
use std::collections::BTreeMap;

/// The paper's listing order of the super_classes (App. E), as FlyWire labels.
pub const PAPER_ORDER: [&str; 9] = [
    "sensory",
    "ascending",
    "optic",
    "central",
    "visual_projection",
    "visual_centrifugal",
    "descending",
    "motor",
    "endocrine",
];

/// The paper's downsampling thresholds (App. E), in [`PAPER_ORDER`].
pub const PAPER_CAPS: [(&str, usize); 9] = [
    ("sensory", 400),
    ("ascending", 200),
    ("optic", 1500),
    ("central", 400),
    ("visual_projection", 120),
    ("visual_centrifugal", 120),
    ("descending", 120),
    ("motor", 100),
    ("endocrine", 60),
];

/// The name given to neurons whose label is empty.
pub const NONE_LABEL: &str = "(none)";

/// [`PAPER_CAPS`] as a map.
pub fn paper_caps() -> BTreeMap<String, usize> {
    PAPER_CAPS.iter().map(|&(k, v)| (k.to_string(), v)).collect()
}

/// One class's chosen neurons.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClassSample {
    /// The super_class label ([`NONE_LABEL`] for an empty one).
    pub name: String,
    /// Neurons of the class in the sample, indices into the input, ascending.
    pub indices: Vec<usize>,
    /// Neurons of the class in the input.
    pub total: usize,
}

/// A label as the analysis names it: the label itself, or [`NONE_LABEL`] if it is empty.
pub fn class_name(label: &str) -> &str {
    if label.is_empty() {
        NONE_LABEL
    } else {
        label
    }
}

/// The stream seed of class `name` under `seed`: SplitMix64 of `seed` xor the FNV-1a hash of the
/// name's bytes.
pub fn class_seed(seed: u64, name: &str) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for &b in name.as_bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    SplitMix64::new(seed ^ h).next_u64()
}

/// The neurons of each class grouped in the documented class order ([`PAPER_ORDER`], then the
/// rest alphabetically), each list ascending; classes absent from `labels` are skipped.
pub fn group<S: AsRef<str>>(labels: &[S]) -> Vec<(String, Vec<usize>)> {
    let mut by: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, l) in labels.iter().enumerate() {
        by.entry(class_name(l.as_ref())).or_default().push(i);
    }
    let mut out = Vec::with_capacity(by.len());
    for name in PAPER_ORDER {
        if let Some(v) = by.remove(name) {
            out.push((name.to_string(), v));
        }
    }
    out.extend(by.into_iter().map(|(k, v)| (k.to_string(), v)));
    out
}

/// Draws `k` of `members` uniformly without replacement (partial Fisher-Yates), sorted ascending.
pub fn choose(members: &[usize], k: usize, rng: &mut SplitMix64) -> Vec<usize> {
    let mut pool = members.to_vec();
    let k = k.min(pool.len());
    for i in 0..k {
        let j = i + rng.below((pool.len() - i) as u64) as usize;
        pool.swap(i, j);
    }
    pool.truncate(k);
    pool.sort_unstable();
    pool
}

/// Stratified sample of neurons by label: each class keeps at most its cap (`caps`, else
/// `default_cap`), classes in the documented order; a class whose cap is 0 is omitted.
pub fn stratified<S: AsRef<str>>(
    labels: &[S],
    caps: &BTreeMap<String, usize>,
    default_cap: usize,
    seed: u64,
) -> Vec<ClassSample> {
    group(labels)
        .into_iter()
        .filter_map(|(name, members)| {
            let cap = caps.get(&name).copied().unwrap_or(default_cap);
            if cap == 0 {
                return None;
            }
            let total = members.len();
            let indices = if total <= cap {
                members
            } else {
                choose(&members, cap, &mut SplitMix64::new(class_seed(seed, &name)))
            };
            Some(ClassSample { name, indices, total })
        })
        .collect()
}
