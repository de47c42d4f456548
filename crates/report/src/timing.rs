//! Wall time per stage, from the instances' manifests: how long the study took on the machine
//! that ran it. These are the only numbers in the report that change from one run to the next
//! with the same results; both renderings keep them in one marked block (see
//! [`crate::markdown::TIMING_BEGIN`]).

use crate::provenance::Provenance;

/// One stage's instances.
#[derive(Debug, Clone, PartialEq)]
pub struct StageTime {
    /// Stage name.
    pub stage: String,
    /// Instances of it in the study.
    pub instances: usize,
    /// Sum of their wall times (seconds).
    pub total_s: f64,
    /// The longest one (seconds).
    pub max_s: f64,
    /// Sum of their CPU times, where recorded (seconds).
    pub cpu_s: f64,
}

/// The study's timing.
#[derive(Debug, Clone, PartialEq)]
pub struct Timing {
    /// Per stage, in the order stages first appear among the instances.
    pub stages: Vec<StageTime>,
    /// Sum of every instance's wall time: the study's cost run one instance at a time.
    pub total_s: f64,
    /// From the earliest start to the latest end: the elapsed time of the run that made them,
    /// meaningful when they were all made by one `flypipe run` (see [`Timing::one_run`]).
    pub span_s: f64,
    /// Whether the instances' runs overlap or follow each other without a gap of more than an
    /// hour, i.e. plausibly one `flypipe run` (cached instances from older runs make the span
    /// meaningless).
    pub one_run: bool,
}

impl Timing {
    /// Sums the instances' records.
    pub fn of(instances: &[Provenance]) -> Timing {
        let mut stages: Vec<StageTime> = Vec::new();
        for p in instances {
            let cpu = p.resources.as_ref().map_or(0.0, |r| r.cpu_s);
            match stages.iter_mut().find(|s| s.stage == p.record.stage) {
                Some(s) => {
                    s.instances += 1;
                    s.total_s += p.wall_s;
                    s.max_s = s.max_s.max(p.wall_s);
                    s.cpu_s += cpu;
                }
                None => stages.push(StageTime { stage: p.record.stage.clone(), instances: 1, total_s: p.wall_s, max_s: p.wall_s, cpu_s: cpu }),
            }
        }
        let total_s = instances.iter().map(|p| p.wall_s).sum();
        let start = instances.iter().map(|p| p.started_unix).fold(f64::INFINITY, f64::min);
        let end = instances.iter().map(|p| p.finished_unix).fold(f64::NEG_INFINITY, f64::max);
        let span_s = if instances.is_empty() { 0.0 } else { end - start };
        // Gaps: sort by start, track the latest end so far.
        let mut by_start: Vec<(f64, f64)> = instances.iter().map(|p| (p.started_unix, p.finished_unix)).collect();
        by_start.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut latest = f64::NEG_INFINITY;
        let mut one_run = true;
        for (s, e) in by_start {
            if latest.is_finite() && s - latest > 3600.0 {
                one_run = false;
            }
            latest = latest.max(e);
        }
        Timing { stages, total_s, span_s, one_run }
    }
}

/// "1 h 02 min", "3 min 20 s", "4.2 s".
pub fn duration(s: f64) -> String {
    if s >= 3600.0 {
        format!("{} h {:02} min", (s / 3600.0) as u64, ((s % 3600.0) / 60.0) as u64)
    } else if s >= 60.0 {
        format!("{} min {:02} s", (s / 60.0) as u64, (s % 60.0) as u64)
    } else {
        format!("{s:.1} s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(stage: &str, start: f64, wall: f64) -> Provenance {
        serde_json::from_value(serde_json::json!({
            "instance": stage, "key": "k", "output_hash": "h",
            "record": {"stage": stage, "code": {"hash": "c"}},
            "started_unix": start, "finished_unix": start + wall, "wall_s": wall,
            "resources": {"threads": 1, "cpu_s": wall}
        }))
        .unwrap()
    }

    #[test]
    fn sums_per_stage_and_spans_the_run() {
        let t = Timing::of(&[p("il", 0.0, 10.0), p("il", 2.0, 30.0), p("ppo", 32.0, 5.0)]);
        assert_eq!(t.stages.len(), 2);
        assert_eq!((t.stages[0].instances, t.stages[0].total_s, t.stages[0].max_s), (2, 40.0, 30.0));
        assert_eq!((t.total_s, t.span_s, t.one_run), (45.0, 37.0, true));
        // An instance cached from a run two hours later is not one run.
        assert!(!Timing::of(&[p("il", 0.0, 10.0), p("ppo", 7210.0, 5.0)]).one_run);
        assert_eq!((duration(4.25), duration(200.0), duration(3720.0)), ("4.2 s".to_string(), "3 min 20 s".to_string(), "1 h 02 min".to_string()));
    }
}
