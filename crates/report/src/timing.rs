//! Wall time per stage, from the instances' manifests: how long the study took on the machine
//! that ran it. These are the only numbers in the report that change from one run to the next
//! with the same results; both renderings keep them in one marked block (see
//! [`crate::markdown::TIMING_BEGIN`]).

use crate::provenance::Provenance;

/// The longest pause between one instance's end and the next one's start that still counts as
/// one run (seconds).
pub const GAP_S: f64 = 60.0;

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
    /// Time during which at least one instance ran (the union of their run intervals): the
    /// elapsed time of a single `flypipe run` that made them all, without the gaps between
    /// separate runs when some instances were cached from earlier ones.
    pub busy_s: f64,
    /// Separate stretches of running (1 for one `flypipe run`; more where instances come from
    /// several runs).
    pub stretches: usize,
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
        // The union of [start, end] intervals, sorted by start; a gap of up to GAP_S (the
        // runner starting the next instance, hashing outputs) stays within one stretch.
        let mut runs: Vec<(f64, f64)> = instances.iter().map(|p| (p.started_unix, p.finished_unix)).collect();
        runs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (mut busy_s, mut stretches) = (0.0, 0usize);
        let mut current: Option<(f64, f64)> = None;
        for (s, e) in runs {
            current = match current {
                Some((a, b)) if s <= b + GAP_S => Some((a, b.max(e))),
                Some((a, b)) => {
                    busy_s += b - a;
                    stretches += 1;
                    Some((s, e))
                }
                None => Some((s, e)),
            };
        }
        if let Some((a, b)) = current {
            busy_s += b - a;
            stretches += 1;
        }
        Timing { stages, total_s, busy_s, stretches }
    }

    /// The sentences under the run-time table (both renderings): the summed wall time, and the
    /// elapsed time of one run or how many separate runs the instances come from.
    pub fn summary(&self) -> String {
        let total = format!("Sum of every instance's wall time: {}.", duration(self.total_s));
        if self.stretches == 1 {
            format!("{total} Elapsed while the instances ran: {} (one run; build excluded).", duration(self.busy_s))
        } else {
            format!("{total} The instances come from {} separate runs (the others were cached); together they ran for {}.", self.stretches, duration(self.busy_s))
        }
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
        // ppo starts 0.5 s after the last il ends: still one run.
        let t = Timing::of(&[p("il", 0.0, 10.0), p("il", 2.0, 30.0), p("ppo", 32.5, 4.5)]);
        assert_eq!(t.stages.len(), 2);
        assert_eq!((t.stages[0].instances, t.stages[0].total_s, t.stages[0].max_s), (2, 40.0, 30.0));
        assert_eq!((t.total_s, t.busy_s, t.stretches), (44.5, 37.0, 1));
        // An instance cached from a run two hours later: two stretches, the gap not counted.
        let two = Timing::of(&[p("il", 0.0, 10.0), p("il", 5.0, 10.0), p("ppo", 7210.0, 5.0)]);
        assert_eq!((two.busy_s, two.stretches), (20.0, 2));
        assert_eq!((duration(4.25), duration(200.0), duration(3720.0)), ("4.2 s".to_string(), "3 min 20 s".to_string(), "1 h 02 min".to_string()));
    }
}
