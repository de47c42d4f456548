//! Transmitter -> sign rule (paper Section 3.1).
//!
//! `W_vu = N_exc(u, v) - N_inh(u, v)`, the sign taken from the presynaptic neuron's transmitter.
//! Excitatory: ACh, Glu, Asp, His; inhibitory: GABA, Gly; everything else (the modulatory DA,
//! 5-HT, OA, and neurons with no transmitter prediction) belongs to neither set: their synapses
//! count in `syn_total` but in neither `N_exc` nor `N_inh`, so their edges carry weight 0.

use serde::{Deserialize, Serialize};

/// Canonical transmitter labels used in the node table and `stats.json`.
pub const TRANSMITTERS: [&str; 10] = ["ACh", "Glu", "GABA", "Gly", "Asp", "His", "DA", "5-HT", "OA", "unknown"];

/// Maps any spelling found in FlyWire tables (Codex `ACH`, `GLUT`, `SER`, `OCT`, ..., full names,
/// the paper's `GLU`) to the canonical label; an empty or unrecognised value gives `"unknown"`.
pub fn canonical_transmitter(raw: &str) -> &'static str {
    match raw.trim().to_ascii_lowercase().as_str() {
        "ach" | "acetylcholine" => "ACh",
        "glu" | "glut" | "glutamate" => "Glu",
        "gaba" => "GABA",
        "gly" | "glycine" => "Gly",
        "asp" | "aspartate" => "Asp",
        "his" | "hist" | "histamine" => "His",
        "da" | "dop" | "dopamine" => "DA",
        "ser" | "5-ht" | "5ht" | "serotonin" => "5-HT",
        "oct" | "oa" | "octopamine" => "OA",
        _ => "unknown",
    }
}

/// Which transmitters count as excitatory and which as inhibitory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SignRule {
    /// Transmitters whose synapses count in `N_exc` (any spelling [`canonical_transmitter`] knows).
    pub excitatory: Vec<String>,
    /// Transmitters whose synapses count in `N_inh`.
    pub inhibitory: Vec<String>,
}

impl Default for SignRule {
    /// The paper's sets: ACh, Glu, Asp, His excitatory; GABA, Gly inhibitory.
    fn default() -> Self {
        SignRule {
            excitatory: ["ACh", "Glu", "Asp", "His"].map(String::from).to_vec(),
            inhibitory: ["GABA", "Gly"].map(String::from).to_vec(),
        }
    }
}

impl SignRule {
    /// Checks that every listed transmitter is known and that the two sets do not overlap.
    pub fn validate(&self) -> anyhow::Result<()> {
        for t in self.excitatory.iter().chain(&self.inhibitory) {
            if canonical_transmitter(t) == "unknown" {
                anyhow::bail!("sign rule: unknown transmitter `{t}` (known: {})", TRANSMITTERS[..9].join(", "));
            }
        }
        for t in &self.excitatory {
            if self.inhibitory.iter().any(|i| canonical_transmitter(i) == canonical_transmitter(t)) {
                anyhow::bail!("sign rule: `{t}` is both excitatory and inhibitory");
            }
        }
        Ok(())
    }

    /// +1 (excitatory), -1 (inhibitory) or 0 (neither: modulatory or unknown) for a transmitter.
    pub fn sign(&self, transmitter: &str) -> i8 {
        let t = canonical_transmitter(transmitter);
        if t == "unknown" {
            return 0;
        }
        if self.excitatory.iter().any(|e| canonical_transmitter(e) == t) {
            1
        } else if self.inhibitory.iter().any(|i| canonical_transmitter(i) == t) {
            -1
        } else {
            0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_rule_per_transmitter() {
        let r = SignRule::default();
        let cases = [
            ("ACH", 1), ("ACh", 1), ("acetylcholine", 1),
            ("GLUT", 1), ("Glu", 1), ("GLU", 1),
            ("ASP", 1), ("HIS", 1),
            ("GABA", -1), ("gaba", -1), ("GLY", -1), ("glycine", -1),
            ("DA", 0), ("dopamine", 0), ("SER", 0), ("5-HT", 0), ("OCT", 0), ("OA", 0),
            ("", 0), ("nan", 0), ("unknown", 0),
        ];
        for (t, s) in cases {
            assert_eq!(r.sign(t), s, "transmitter {t:?}");
        }
    }

    #[test]
    fn configurable_sets() {
        // Shiu et al. 2024: glutamate inhibitory.
        let r = SignRule { excitatory: vec!["ACh".into()], inhibitory: vec!["GABA".into(), "GLUT".into()] };
        r.validate().unwrap();
        assert_eq!(r.sign("Glu"), -1);
        assert_eq!(r.sign("ACH"), 1);
        assert_eq!(r.sign("His"), 0);
        let bad = SignRule { excitatory: vec!["ACh".into(), "Glu".into()], inhibitory: vec!["GLUT".into()] };
        assert!(bad.validate().unwrap_err().to_string().contains("both"));
        let bad = SignRule { excitatory: vec!["ACHH".into()], inhibitory: vec![] };
        assert!(bad.validate().unwrap_err().to_string().contains("unknown transmitter"));
    }
}
