//! Where the stage processes run: the `executor:` block of `pipeline.yaml` (`local`, today's
//! default, or `slurm`), and what each stage asks of a cluster (`resources:`). None of it enters
//! a cache key: the same instance built by either executor has the same key and, the stages being
//! deterministic, the same bytes.
//!
//! ```yaml
//! executor:
//!   kind: local                  # or slurm; `flypipe run --executor slurm` overrides
//!   slurm: {poll_s: 1, poll_max_s: 30, latency_wait_s: 60, max_resubmits: 2, arrays: true}
//!   resources: {cpus: 1, mem: 2G, time: "1:00:00"}   # every stage's defaults
//! stages:
//!   il:
//!     resources: {cpus: 2, mem: 6G, gpus: 0, partition: gpu, extra: [--account=lab]}
//! ```

use crate::value::Value;
use std::collections::BTreeMap;

/// Which executor runs the stage processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExecutorKind {
    /// Child processes of the runner, on this machine.
    Local,
    /// Slurm jobs (`sbatch`), into the same cache on a shared filesystem.
    Slurm,
}

impl ExecutorKind {
    /// Parses `local` / `slurm`.
    pub fn parse(s: &str) -> Result<ExecutorKind, String> {
        match s {
            "local" => Ok(ExecutorKind::Local),
            "slurm" => Ok(ExecutorKind::Slurm),
            other => Err(format!("unknown executor `{other}` (executors: local, slurm)")),
        }
    }
}

/// How the runner talks to Slurm.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmSettings {
    /// First interval between `squeue` polls, in seconds.
    pub poll_s: f64,
    /// The interval grows by half while nothing changes, up to this, in seconds.
    pub poll_max_s: f64,
    /// How long a finished job's cache entry may take to become visible here (shared-filesystem
    /// latency), in seconds.
    pub latency_wait_s: f64,
    /// How many times an instance whose node failed (NODE_FAIL) is resubmitted, each time with
    /// the failed nodes excluded.
    pub max_resubmits: u32,
    /// Submit the ready instances of one stage as one job array (they share resources).
    pub arrays: bool,
    /// Consecutive failed `squeue` calls tolerated (with back-off) before the runner gives up
    /// waiting; the jobs keep running and a rerun adopts them.
    pub squeue_retries: u32,
}

impl Default for SlurmSettings {
    fn default() -> Self {
        SlurmSettings { poll_s: 1.0, poll_max_s: 30.0, latency_wait_s: 60.0, max_resubmits: 2, arrays: true, squeue_retries: 10 }
    }
}

/// What one stage's job asks of the cluster.
#[derive(Debug, Clone, PartialEq)]
pub struct JobResources {
    /// CPUs per task (`--cpus-per-task`); also the stage's thread count (`FLYPIPE_THREADS`).
    pub cpus: u32,
    /// Memory (`--mem`): an integer with an optional K, M, G or T suffix; none = the cluster's
    /// default.
    pub mem: Option<String>,
    /// GPUs (`--gres=gpu:N`); 0 asks for none.
    pub gpus: u32,
    /// Time limit (`--time`): `MM`, `MM:SS`, `HH:MM:SS`, `D-HH`, `D-HH:MM` or `D-HH:MM:SS`.
    pub time: Option<String>,
    /// Partition (`--partition`); none = the cluster's default.
    pub partition: Option<String>,
    /// Further `sbatch` flags, passed as written (`--account=lab`, `--constraint=avx512`).
    pub extra: Vec<String>,
}

impl Default for JobResources {
    fn default() -> Self {
        JobResources { cpus: 1, mem: None, gpus: 0, time: None, partition: None, extra: Vec::new() }
    }
}

/// The fields a `resources:` mapping may set.
pub const RESOURCE_FIELDS: &[&str] = &["cpus", "mem", "gpus", "time", "partition", "extra"];

fn positive_int(field: &str, v: &Value, min: i64) -> Result<u32, String> {
    match v {
        Value::Int(i) if *i >= min && *i <= u32::MAX as i64 => Ok(*i as u32),
        other => Err(format!("`{field}`: expected an integer >= {min}, found {} {other}", other.type_name())),
    }
}

fn seconds(field: &str, v: &Value) -> Result<f64, String> {
    match v {
        Value::Int(i) if *i > 0 => Ok(*i as f64),
        Value::Float(f) if *f > 0.0 && f.is_finite() => Ok(*f),
        other => Err(format!("`{field}`: expected a positive number of seconds, found {} {other}", other.type_name())),
    }
}

fn optional_str(field: &str, v: &Value) -> Result<Option<String>, String> {
    match v {
        Value::Null => Ok(None),
        Value::Str(s) if !s.trim().is_empty() => Ok(Some(s.trim().to_string())),
        Value::Int(i) => Ok(Some(i.to_string())),
        other => Err(format!("`{field}`: expected a string, found {} {other}", other.type_name())),
    }
}

/// Checks a Slurm memory size: `4000`, `500M`, `6G`, `1T`.
pub fn check_mem(s: &str) -> Result<(), String> {
    let digits = s.trim_end_matches(['K', 'M', 'G', 'T', 'k', 'm', 'g', 't']);
    if digits.is_empty() || !digits.chars().all(|c| c.is_ascii_digit()) || s.len() - digits.len() > 1 {
        return Err(format!("`mem`: `{s}` is not a Slurm memory size (an integer with an optional K, M, G or T suffix, like 6G)"));
    }
    Ok(())
}

/// Checks a Slurm time limit: `30`, `30:00`, `2:00:00`, `1-12`, `1-12:00`, `1-12:00:00`.
pub fn check_time(s: &str) -> Result<(), String> {
    let bad = || format!("`time`: `{s}` is not a Slurm time limit (MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS)");
    let (days, rest) = match s.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, s),
    };
    let parts: Vec<&str> = rest.split(':').collect();
    let all_digits = |p: &str| !p.is_empty() && p.chars().all(|c| c.is_ascii_digit());
    if days.is_some_and(|d| !all_digits(d)) || !parts.iter().all(|p| all_digits(p)) || parts.len() > 3 {
        return Err(bad());
    }
    Ok(())
}

impl JobResources {
    /// Sets one field from a `pipeline.yaml` value; the message names the field.
    pub fn set(&mut self, field: &str, v: &Value) -> Result<(), String> {
        match field {
            "cpus" => self.cpus = positive_int(field, v, 1)?,
            "gpus" => self.gpus = positive_int(field, v, 0)?,
            "mem" => {
                self.mem = optional_str(field, v)?;
                if let Some(m) = &self.mem {
                    check_mem(m)?;
                }
            }
            "time" => {
                self.time = optional_str(field, v)?;
                if let Some(t) = &self.time {
                    check_time(t)?;
                }
            }
            "partition" => self.partition = optional_str(field, v)?,
            "extra" => {
                let Value::List(items) = v else { return Err(format!("`extra`: expected a list of sbatch flags, found {} {v}", v.type_name())) };
                self.extra = items
                    .iter()
                    .map(|x| match x {
                        Value::Str(s) if s.starts_with('-') => Ok(s.clone()),
                        other => Err(format!("`extra`: `{other}` is not an sbatch flag (flags start with -)")),
                    })
                    .collect::<Result<_, _>>()?;
            }
            other => return Err(format!("unknown resource `{other}` (resources: {})", RESOURCE_FIELDS.join(", "))),
        }
        Ok(())
    }

    /// These resources with `overrides` (a stage's `resources:` mapping) laid over them.
    pub fn with(&self, overrides: &BTreeMap<String, Value>) -> Result<JobResources, String> {
        let mut r = self.clone();
        for (k, v) in overrides {
            r.set(k, v)?;
        }
        Ok(r)
    }
}

/// The `executor:` block.
#[derive(Debug, Clone, PartialEq)]
pub struct ExecutorConfig {
    /// The executor in force.
    pub kind: ExecutorKind,
    /// Slurm settings (used by the slurm executor).
    pub slurm: SlurmSettings,
    /// Every stage's default resources.
    pub resources: JobResources,
}

impl Default for ExecutorConfig {
    fn default() -> Self {
        ExecutorConfig { kind: ExecutorKind::Local, slurm: SlurmSettings::default(), resources: JobResources::default() }
    }
}

/// The keys the `executor:` block may hold.
pub const EXECUTOR_FIELDS: &[&str] = &["kind", "slurm", "resources"];
/// The keys `executor.slurm` may hold.
pub const SLURM_FIELDS: &[&str] = &["poll_s", "poll_max_s", "latency_wait_s", "max_resubmits", "arrays", "squeue_retries"];

impl ExecutorConfig {
    /// Sets `path` (`kind`, `slurm.FIELD`, `resources.FIELD`, or `slurm` / `resources` with a
    /// mapping) from a value; the message names the field.
    pub fn set(&mut self, path: &str, v: &Value) -> Result<(), String> {
        match path.split_once('.') {
            None => match (path, v) {
                ("kind", Value::Str(s)) => self.kind = ExecutorKind::parse(s)?,
                ("kind", other) => return Err(format!("`kind`: expected local or slurm, found {} {other}", other.type_name())),
                ("slurm" | "resources", Value::Map(m)) => {
                    for (k, x) in m {
                        self.set(&format!("{path}.{k}"), x)?;
                    }
                }
                ("slurm" | "resources", other) => return Err(format!("`{path}`: expected a mapping, found {} {other}", other.type_name())),
                (other, _) => return Err(format!("unknown executor setting `{other}` (settings: {})", EXECUTOR_FIELDS.join(", "))),
            },
            Some(("resources", field)) => self.resources.set(field, v)?,
            Some(("slurm", field)) => {
                let s = &mut self.slurm;
                match field {
                    "poll_s" => s.poll_s = seconds(field, v)?,
                    "poll_max_s" => s.poll_max_s = seconds(field, v)?,
                    "latency_wait_s" => s.latency_wait_s = seconds(field, v)?,
                    "max_resubmits" => s.max_resubmits = positive_int(field, v, 0)?,
                    "squeue_retries" => s.squeue_retries = positive_int(field, v, 0)?,
                    "arrays" => match v {
                        Value::Bool(b) => s.arrays = *b,
                        other => return Err(format!("`arrays`: expected true or false, found {} {other}", other.type_name())),
                    },
                    other => return Err(format!("unknown slurm setting `{other}` (settings: {})", SLURM_FIELDS.join(", "))),
                }
                if s.poll_max_s < s.poll_s {
                    s.poll_max_s = s.poll_s;
                }
            }
            Some((other, _)) => return Err(format!("unknown executor setting `{other}` (settings: {})", EXECUTOR_FIELDS.join(", "))),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn map(pairs: &[(&str, Value)]) -> Value {
        Value::Map(pairs.iter().map(|(k, v)| (k.to_string(), v.clone())).collect())
    }

    #[test]
    fn settings_parse_and_name_the_field() {
        let mut c = ExecutorConfig::default();
        c.set("kind", &Value::Str("slurm".into())).unwrap();
        c.set("slurm", &map(&[("poll_s", Value::Float(0.5)), ("arrays", Value::Bool(false))])).unwrap();
        c.set("resources", &map(&[("cpus", Value::Int(4)), ("mem", Value::Str("6G".into())), ("time", Value::Str("1-12:00".into()))])).unwrap();
        assert_eq!(c.kind, ExecutorKind::Slurm);
        assert_eq!(c.slurm.poll_s, 0.5);
        assert!(!c.slurm.arrays);
        assert_eq!((c.resources.cpus, c.resources.mem.as_deref(), c.resources.time.as_deref()), (4, Some("6G"), Some("1-12:00")));
        for (path, v, want) in [
            ("kind", Value::Str("k8s".into()), "unknown executor `k8s` (executors: local, slurm)"),
            ("resources.mem", Value::Str("6GB".into()), "`mem`: `6GB` is not a Slurm memory size (an integer with an optional K, M, G or T suffix, like 6G)"),
            ("resources.time", Value::Str("2h".into()), "`time`: `2h` is not a Slurm time limit (MM, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS)"),
            ("resources.cpus", Value::Int(0), "`cpus`: expected an integer >= 1, found integer 0"),
            ("resources.extra", Value::List(vec![Value::Str("account=x".into())]), "`extra`: `account=x` is not an sbatch flag (flags start with -)"),
            ("resources.gpu", Value::Int(1), "unknown resource `gpu` (resources: cpus, mem, gpus, time, partition, extra)"),
            ("slurm.poll", Value::Int(1), "unknown slurm setting `poll` (settings: poll_s, poll_max_s, latency_wait_s, max_resubmits, arrays, squeue_retries)"),
            ("slurm.poll_s", Value::Int(-1), "`poll_s`: expected a positive number of seconds, found integer -1"),
        ] {
            assert_eq!(c.clone().set(path, &v).unwrap_err(), want, "{path}");
        }
    }

    #[test]
    fn stage_resources_lay_over_the_defaults() {
        let base = JobResources { cpus: 1, mem: Some("2G".into()), ..Default::default() };
        let over: BTreeMap<String, Value> = [("cpus".to_string(), Value::Int(2)), ("gpus".to_string(), Value::Int(1))].into();
        let r = base.with(&over).unwrap();
        assert_eq!((r.cpus, r.gpus, r.mem.as_deref()), (2, 1, Some("2G")));
        for ok in ["30", "30:00", "2:00:00", "1-12", "1-12:00:00"] {
            check_time(ok).unwrap();
        }
        for bad in ["", "1:2:3:4", "a-1", "1-", ":30"] {
            assert!(check_time(bad).is_err(), "{bad}");
        }
        for ok in ["4000", "500M", "6G", "1t"] {
            check_mem(ok).unwrap();
        }
        for bad in ["", "G", "6GG", "1.5G"] {
            assert!(check_mem(bad).is_err(), "{bad}");
        }
    }
}
