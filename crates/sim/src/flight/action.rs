//! The flight policy's action: the wing-beat generator's modulations, normalised to [-1, 1].
//!
//! flybody's flight policy adds residuals to its pattern generator's joint targets and modulates
//! the beat frequency (12 actions with head and abdomen; here the body has only the wings). Our
//! policy acts one level up, on the modulations our expert acts through ([`super::controller`]):
//! per wing the stroke amplitude (a factor), the stroke offset and the rotation offset, and the
//! common beat frequency (flybody's +-5%), so [`ACT_DIM`] = 7. The generator turns them into
//! joint targets at its own phase; nothing in the action is a joint angle. A deviation from
//! flybody, stated in `pipeline.yaml` (flight_rollouts) and the report.

use super::wingbeat::{Stroke, WingBeat, BEAT_HZ};

/// Action length: per wing (left, right) amplitude, stroke offset, rotation offset; frequency.
pub const ACT_DIM: usize = 7;

/// What +-1 of each action means: amplitude factor 1 +- 0.15, stroke offset +- 0.5 rad,
/// rotation offset +- 0.5 rad (per wing, left then right), frequency +- 5% (flybody's). The
/// expert's own bounds fall inside (amplitude difference 0.15, stroke offset 0.5, rotation
/// 0.3 + 0.2 rad).
pub const SCALE: [f64; ACT_DIM] = [0.15, 0.5, 0.5, 0.15, 0.5, 0.5, 0.05];

/// The action's blocks, for the dataset's layout: (name, size, doc).
pub const LAYOUT: [(&str, usize, &str); 2] = [
    ("wings", 6, "per wing (left, right): stroke amplitude factor - 1 (/0.15), stroke offset (/0.5 rad), rotation offset (/0.5 rad), from the tuned template"),
    ("frequency", 1, "beat frequency / 218 Hz - 1 (/0.05)"),
];

/// The normalised action that puts `beat`'s strokes and frequency on `base` (the inverse of
/// [`apply`] up to rounding; values outside [-1, 1] where the beat is outside the range).
pub fn of_beat(base: &Stroke, beat: &WingBeat) -> [f32; ACT_DIM] {
    let w = |s: &Stroke| [(s.amp / base.amp - 1.0) / SCALE[0], (s.offset - base.offset) / SCALE[1], (s.pitch_offset - base.pitch_offset) / SCALE[2]];
    let (l, r) = (w(&beat.left), w(&beat.right));
    [l[0], l[1], l[2], r[0], r[1], r[2], (beat.freq_hz / BEAT_HZ - 1.0) / SCALE[6]].map(|x| x as f32)
}

/// Sets `beat`'s strokes and frequency from the normalised action `a` (each clipped to [-1, 1])
/// over `base`; the phase runs on.
pub fn apply(base: &Stroke, a: &[f32], beat: &mut WingBeat) {
    assert_eq!(a.len(), ACT_DIM, "a flight action has {ACT_DIM} values");
    let c = |i: usize| (a[i] as f64).clamp(-1.0, 1.0) * SCALE[i];
    let wing = |k: usize| Stroke { offset: base.offset + c(k + 1), pitch_offset: base.pitch_offset + c(k + 2), ..base.scaled(1.0 + c(k)) };
    beat.left = wing(0);
    beat.right = wing(3);
    beat.freq_hz = BEAT_HZ * (1.0 + c(6));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_action_and_its_beat_invert_each_other() {
        let base = Stroke::TUNED;
        let a = [0.3f32, -0.5, 0.9, -1.0, 0.0, 0.25, -0.4];
        let mut beat = WingBeat::symmetric(base, BEAT_HZ);
        beat.phase = 1.25;
        apply(&base, &a, &mut beat);
        assert_eq!(beat.phase, 1.25);
        let back = of_beat(&base, &beat);
        for i in 0..ACT_DIM {
            assert!((back[i] - a[i]).abs() < 1e-6, "{i}: {} vs {}", back[i], a[i]);
        }
        // Out of range is clipped; the nominal beat is the zero action.
        apply(&base, &[5.0; ACT_DIM], &mut beat);
        assert!((beat.freq_hz - BEAT_HZ * 1.05).abs() < 1e-9 && (beat.left.amp - base.amp * 1.15).abs() < 1e-12);
        assert!(of_beat(&base, &WingBeat::symmetric(base, BEAT_HZ)).iter().all(|&x| x == 0.0));
    }
}
