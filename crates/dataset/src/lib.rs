//! The expert-rollout dataset that the `rollouts` stage writes and the `il` stage reads.
//!
//! A dataset folder holds three files:
//!
//! | file | content |
//! | --- | --- |
//! | `steps.parquet` | one row per control step of a kept episode: `episode` int32, `step` int32, `obs` fixed_size_list<float32>[obs_dim], `expert_mean`, `expert_std`, `action` fixed_size_list<float32>[act_dim], `reward` float32, `cmd_speed` float32 (mm/s), `cmd_yaw_rate` float32 (rad/s), `start` utf8 (`rest` / `walking`) |
//! | `episodes.parquet` | one row per episode run (kept or not): `episode`, `seed` int64, `cmd_speed`, `cmd_yaw_rate`, `start`, `length` int32 (control steps), `success` bool, `kept` bool, `drop_reason` utf8 (`""` when kept), `angle_error_deg`, `position_error_mm`, `forward_speed_mm_s`, `yaw_rate_rad_s`, `episode_return` float32, `split` utf8 ([`SPLITS`]: which held-out set the episode belongs to) |
//! | `summary.json` | [`Summary`]: dimensions, the observation and action layouts, the control step, counts, data source |
//! | `env.json` | (written by the `rollouts` stage) the task set-up the data were made under: `flypipe_sim::world::EnvSpec` |
//!
//! Rows of `steps.parquet` are ordered by (episode, step) and steps are contiguous from 0, so a
//! reader can cut sequences for truncated backpropagation through time without sorting.
//! Everything opens from Python: `pyarrow.parquet.read_table("steps.parquet")`.

#![deny(missing_docs)]

pub mod ambiguity;

use anyhow::{anyhow, bail, Context, Result};
use arrow_array::{
    Array, ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Int32Array, Int64Array, RecordBatch, StringArray,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// One named block of the observation vector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObsField {
    /// Name, e.g. `joint_angles`.
    pub name: String,
    /// Number of floats.
    pub size: usize,
    /// Units and meaning, one line.
    pub doc: String,
}

/// The values of an episode's `split`: `train`; `val_seed`, a held-out repetition (seed) of a
/// training command and start; `val_command`, a command between the training ones, never
/// trained on.
pub const SPLITS: [&str; 3] = ["train", "val_seed", "val_command"];

/// `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Length of `obs`.
    pub obs_dim: usize,
    /// Length of `expert_mean`, `expert_std` and `action`.
    pub act_dim: usize,
    /// The observation vector, in order; sizes add up to `obs_dim`.
    pub obs_layout: Vec<ObsField>,
    /// The action vector, in order (e.g. `joints`, `adhesion`); sizes add up to `act_dim`.
    pub act_layout: Vec<ObsField>,
    /// Seconds per control step.
    pub control_dt: f64,
    /// Episodes rolled out.
    pub episodes_run: usize,
    /// Episodes kept (successful and longer than the minimum length).
    pub episodes_kept: usize,
    /// Dropped episodes by reason.
    pub dropped: std::collections::BTreeMap<String, usize>,
    /// Steps in `steps.parquet`.
    pub steps: usize,
    /// Where the data came from (e.g. `neuromechfly-hybrid-cpg-expert`, plus the connectome's source when relevant).
    pub data_source: String,
}

/// The kept steps, column by column; `obs`, `expert_*` and `action` are flattened row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Steps {
    /// Episode id per row.
    pub episode: Vec<i32>,
    /// Control step within the episode, from 0.
    pub step: Vec<i32>,
    /// Observations, `rows x obs_dim`.
    pub obs: Vec<f32>,
    /// Expert Gaussian means, `rows x act_dim`.
    pub expert_mean: Vec<f32>,
    /// Expert Gaussian standard deviations, `rows x act_dim`.
    pub expert_std: Vec<f32>,
    /// Applied actions, `rows x act_dim`.
    pub action: Vec<f32>,
    /// Reward per step.
    pub reward: Vec<f32>,
    /// Commanded speed (mm/s).
    pub cmd_speed: Vec<f32>,
    /// Commanded yaw rate (rad/s).
    pub cmd_yaw_rate: Vec<f32>,
    /// `rest` or `walking`.
    pub start: Vec<String>,
}

impl Steps {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.episode.len()
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.episode.is_empty()
    }

    /// `(first row, length)` of each episode, in file order.
    pub fn episode_spans(&self) -> Vec<(usize, usize)> {
        let mut spans = Vec::new();
        let mut start = 0;
        for i in 1..=self.len() {
            if i == self.len() || self.episode[i] != self.episode[start] {
                spans.push((start, i - start));
                start = i;
            }
        }
        spans
    }
}

/// One episode's record.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// Episode id.
    pub episode: i32,
    /// Seed of its initial state and noise.
    pub seed: i64,
    /// Commanded speed (mm/s).
    pub cmd_speed: f32,
    /// Commanded yaw rate (rad/s).
    pub cmd_yaw_rate: f32,
    /// `rest` or `walking`.
    pub start: String,
    /// Control steps run.
    pub length: i32,
    /// Whether it ran to its end without termination.
    pub success: bool,
    /// Whether its steps are in `steps.parquet`.
    pub kept: bool,
    /// Why it was dropped (`""` when kept).
    pub drop_reason: String,
    /// Mean absolute heading error (degrees).
    pub angle_error_deg: f32,
    /// Mean position error (mm).
    pub position_error_mm: f32,
    /// Mean forward speed (mm/s).
    pub forward_speed_mm_s: f32,
    /// Mean yaw rate (rad/s).
    pub yaw_rate_rad_s: f32,
    /// Sum of rewards.
    pub episode_return: f32,
    /// Held-out set ([`SPLITS`]).
    pub split: String,
}

fn props() -> Result<WriterProperties> {
    Ok(WriterProperties::builder().set_compression(Compression::ZSTD(ZstdLevel::try_new(1)?)).set_max_row_group_row_count(Some(1 << 16)).build())
}

fn write(path: &Path, cols: Vec<(&str, ArrayRef)>) -> Result<()> {
    let fields: Vec<Field> = cols.iter().map(|(n, a)| Field::new(*n, a.data_type().clone(), false)).collect();
    let schema = Arc::new(Schema::new(fields));
    let batch = RecordBatch::try_new(schema.clone(), cols.into_iter().map(|(_, a)| a).collect())?;
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = ArrowWriter::try_new(f, schema, Some(props()?))?;
    w.write(&batch)?;
    w.close()?;
    Ok(())
}

fn fixed(values: &[f32], width: usize) -> Result<ArrayRef> {
    let item = Arc::new(Field::new("item", DataType::Float32, false));
    Ok(Arc::new(FixedSizeListArray::try_new(item, width as i32, Arc::new(Float32Array::from(values.to_vec())), None)?))
}

/// Writes `steps.parquet`; checks that every column has the rows it should.
pub fn write_steps(path: &Path, s: &Steps, obs_dim: usize, act_dim: usize) -> Result<()> {
    let n = s.len();
    for (name, len, want) in [
        ("step", s.step.len(), n),
        ("obs", s.obs.len(), n * obs_dim),
        ("expert_mean", s.expert_mean.len(), n * act_dim),
        ("expert_std", s.expert_std.len(), n * act_dim),
        ("action", s.action.len(), n * act_dim),
        ("reward", s.reward.len(), n),
        ("cmd_speed", s.cmd_speed.len(), n),
        ("cmd_yaw_rate", s.cmd_yaw_rate.len(), n),
        ("start", s.start.len(), n),
    ] {
        if len != want {
            bail!("{}: column `{name}` has {len} values, expected {want}", path.display());
        }
    }
    write(
        path,
        vec![
            ("episode", Arc::new(Int32Array::from(s.episode.clone())) as ArrayRef),
            ("step", Arc::new(Int32Array::from(s.step.clone()))),
            ("obs", fixed(&s.obs, obs_dim)?),
            ("expert_mean", fixed(&s.expert_mean, act_dim)?),
            ("expert_std", fixed(&s.expert_std, act_dim)?),
            ("action", fixed(&s.action, act_dim)?),
            ("reward", Arc::new(Float32Array::from(s.reward.clone()))),
            ("cmd_speed", Arc::new(Float32Array::from(s.cmd_speed.clone()))),
            ("cmd_yaw_rate", Arc::new(Float32Array::from(s.cmd_yaw_rate.clone()))),
            ("start", Arc::new(StringArray::from_iter_values(s.start.iter()))),
        ],
    )
}

/// Writes `episodes.parquet`.
pub fn write_episodes(path: &Path, eps: &[Episode]) -> Result<()> {
    let f32s = |f: fn(&Episode) -> f32| Arc::new(Float32Array::from_iter_values(eps.iter().map(f))) as ArrayRef;
    write(
        path,
        vec![
            ("episode", Arc::new(Int32Array::from_iter_values(eps.iter().map(|e| e.episode))) as ArrayRef),
            ("seed", Arc::new(Int64Array::from_iter_values(eps.iter().map(|e| e.seed)))),
            ("cmd_speed", f32s(|e| e.cmd_speed)),
            ("cmd_yaw_rate", f32s(|e| e.cmd_yaw_rate)),
            ("start", Arc::new(StringArray::from_iter_values(eps.iter().map(|e| e.start.as_str())))),
            ("length", Arc::new(Int32Array::from_iter_values(eps.iter().map(|e| e.length)))),
            ("success", Arc::new(BooleanArray::from(eps.iter().map(|e| e.success).collect::<Vec<_>>()))),
            ("kept", Arc::new(BooleanArray::from(eps.iter().map(|e| e.kept).collect::<Vec<_>>()))),
            ("drop_reason", Arc::new(StringArray::from_iter_values(eps.iter().map(|e| e.drop_reason.as_str())))),
            ("angle_error_deg", f32s(|e| e.angle_error_deg)),
            ("position_error_mm", f32s(|e| e.position_error_mm)),
            ("forward_speed_mm_s", f32s(|e| e.forward_speed_mm_s)),
            ("yaw_rate_rad_s", f32s(|e| e.yaw_rate_rad_s)),
            ("episode_return", f32s(|e| e.episode_return)),
            ("split", Arc::new(StringArray::from_iter_values(eps.iter().map(|e| e.split.as_str())))),
        ],
    )
}

/// Writes `summary.json` (checks that the layout adds up).
pub fn write_summary(path: &Path, s: &Summary) -> Result<()> {
    let total: usize = s.obs_layout.iter().map(|f| f.size).sum();
    if total != s.obs_dim {
        bail!("summary: observation layout adds up to {total}, obs_dim is {}", s.obs_dim);
    }
    let total: usize = s.act_layout.iter().map(|f| f.size).sum();
    if total != s.act_dim {
        bail!("summary: action layout adds up to {total}, act_dim is {}", s.act_dim);
    }
    std::fs::write(path, serde_json::to_string_pretty(s)?).with_context(|| format!("writing {}", path.display()))
}

/// Reads `summary.json`.
pub fn read_summary(path: &Path) -> Result<Summary> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a rollout summary", path.display()))
}

fn read_batches(path: &Path) -> Result<Vec<RecordBatch>> {
    let f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(f).with_context(|| format!("{}: not a Parquet file", path.display()))?.build()?;
    reader.collect::<Result<Vec<_>, _>>().with_context(|| format!("reading {}", path.display()))
}

/// A column of one batch, downcast to `T`, with an error naming the file and column.
fn col<'a, T: 'static>(path: &Path, b: &'a RecordBatch, name: &str) -> Result<&'a T> {
    let c = b.column_by_name(name).ok_or_else(|| anyhow!("{}: missing column `{name}`", path.display()))?;
    c.as_any().downcast_ref::<T>().ok_or_else(|| anyhow!("{}: column `{name}` has type {}, not the expected one", path.display(), c.data_type()))
}

fn fixed_values(path: &Path, b: &RecordBatch, name: &str, width: usize, out: &mut Vec<f32>) -> Result<()> {
    let l: &FixedSizeListArray = col(path, b, name)?;
    if l.value_length() as usize != width {
        bail!("{}: column `{name}` has width {}, summary.json says {width}", path.display(), l.value_length());
    }
    let v = l.values().as_any().downcast_ref::<Float32Array>().ok_or_else(|| anyhow!("{}: column `{name}` is not float32", path.display()))?;
    let start = l.offset() * width;
    out.extend_from_slice(&v.values()[start..start + l.len() * width]);
    Ok(())
}

/// Reads `steps.parquet`, checking column types, widths, finiteness and step order; errors name
/// the file, the row and the column.
pub fn read_steps(path: &Path, obs_dim: usize, act_dim: usize) -> Result<Steps> {
    let mut s = Steps::default();
    for b in read_batches(path)? {
        s.episode.extend(col::<Int32Array>(path, &b, "episode")?.values());
        s.step.extend(col::<Int32Array>(path, &b, "step")?.values());
        fixed_values(path, &b, "obs", obs_dim, &mut s.obs)?;
        fixed_values(path, &b, "expert_mean", act_dim, &mut s.expert_mean)?;
        fixed_values(path, &b, "expert_std", act_dim, &mut s.expert_std)?;
        fixed_values(path, &b, "action", act_dim, &mut s.action)?;
        s.reward.extend(col::<Float32Array>(path, &b, "reward")?.values());
        s.cmd_speed.extend(col::<Float32Array>(path, &b, "cmd_speed")?.values());
        s.cmd_yaw_rate.extend(col::<Float32Array>(path, &b, "cmd_yaw_rate")?.values());
        s.start.extend(col::<StringArray>(path, &b, "start")?.iter().map(|x| x.unwrap_or("").to_string()));
    }
    for i in 0..s.len() {
        let expected = if i > 0 && s.episode[i] == s.episode[i - 1] { s.step[i - 1] + 1 } else { 0 };
        if s.step[i] != expected {
            bail!("{}: row {i}, column `step`: {} (expected {expected}: steps must be contiguous per episode)", path.display(), s.step[i]);
        }
        for (name, v, w) in [("obs", &s.obs, obs_dim), ("expert_mean", &s.expert_mean, act_dim), ("expert_std", &s.expert_std, act_dim)] {
            if let Some(j) = v[i * w..(i + 1) * w].iter().position(|x| !x.is_finite()) {
                bail!("{}: row {i}, column `{name}`[{j}]: not finite", path.display());
            }
        }
        if let Some(j) = s.expert_std[i * act_dim..(i + 1) * act_dim].iter().position(|&x| x <= 0.0) {
            bail!("{}: row {i}, column `expert_std`[{j}]: must be positive", path.display());
        }
    }
    Ok(s)
}

/// Reads `episodes.parquet`.
pub fn read_episodes(path: &Path) -> Result<Vec<Episode>> {
    let mut out = Vec::new();
    for b in read_batches(path)? {
        let f = |name: &str| col::<Float32Array>(path, &b, name);
        let (ep, seed, len) = (col::<Int32Array>(path, &b, "episode")?, col::<Int64Array>(path, &b, "seed")?, col::<Int32Array>(path, &b, "length")?);
        let (v, psi, start) = (f("cmd_speed")?, f("cmd_yaw_rate")?, col::<StringArray>(path, &b, "start")?);
        let (succ, kept, why) = (col::<BooleanArray>(path, &b, "success")?, col::<BooleanArray>(path, &b, "kept")?, col::<StringArray>(path, &b, "drop_reason")?);
        let (ae, pe, fs, yr, ret) = (f("angle_error_deg")?, f("position_error_mm")?, f("forward_speed_mm_s")?, f("yaw_rate_rad_s")?, f("episode_return")?);
        let split = col::<StringArray>(path, &b, "split")?;
        for i in 0..b.num_rows() {
            let sp = split.value(i);
            if !SPLITS.contains(&sp) {
                bail!("{}: episode row {i}: split {sp:?} is none of {SPLITS:?}", path.display());
            }
            out.push(Episode {
                episode: ep.value(i),
                seed: seed.value(i),
                cmd_speed: v.value(i),
                cmd_yaw_rate: psi.value(i),
                start: start.value(i).to_string(),
                length: len.value(i),
                success: succ.value(i),
                kept: kept.value(i),
                drop_reason: why.value(i).to_string(),
                angle_error_deg: ae.value(i),
                position_error_mm: pe.value(i),
                forward_speed_mm_s: fs.value(i),
                yaw_rate_rad_s: yr.value(i),
                episode_return: ret.value(i),
                split: sp.to_string(),
            });
        }
    }
    Ok(out)
}

/// A dataset folder read whole.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// `summary.json`.
    pub summary: Summary,
    /// `steps.parquet`.
    pub steps: Steps,
    /// `episodes.parquet`.
    pub episodes: Vec<Episode>,
}

impl Dataset {
    /// Reads `dir/summary.json`, `dir/steps.parquet` and `dir/episodes.parquet`.
    pub fn read(dir: &Path) -> Result<Dataset> {
        let summary = read_summary(&dir.join("summary.json"))?;
        let steps = read_steps(&dir.join("steps.parquet"), summary.obs_dim, summary.act_dim)?;
        let episodes = read_episodes(&dir.join("episodes.parquet"))?;
        if steps.len() != summary.steps {
            bail!("{}: {} rows, summary.json says {}", dir.join("steps.parquet").display(), steps.len(), summary.steps);
        }
        Ok(Dataset { summary, steps, episodes })
    }

    /// Writes the three files into `dir`.
    pub fn write(&self, dir: &Path) -> Result<()> {
        write_summary(&dir.join("summary.json"), &self.summary)?;
        write_steps(&dir.join("steps.parquet"), &self.steps, self.summary.obs_dim, self.summary.act_dim)?;
        write_episodes(&dir.join("episodes.parquet"), &self.episodes)
    }
}

/// Demonstrations from a known teacher, for tests and benchmarks (label them so in
/// `data_source`): every episode kept and successful, commands zero, applied action = mean.
#[derive(Debug, Clone)]
pub struct Demonstrations<'a> {
    /// Length of an observation.
    pub obs_dim: usize,
    /// Length of an action.
    pub act_dim: usize,
    /// Number of episodes.
    pub episodes: usize,
    /// Control steps per episode.
    pub len: usize,
    /// The `start` of every step and episode (`rest` / `walking`).
    pub start: &'a str,
    /// Seconds per control step.
    pub control_dt: f64,
    /// `summary.json`'s data source.
    pub data_source: &'a str,
    /// Doc line of the single observation block.
    pub obs_doc: &'a str,
    /// The last this many episodes are held out (`split = val_seed`), the others `train`.
    pub heldout: usize,
}

impl Demonstrations<'_> {
    /// The dataset; `row(episode, step)` gives (observation, expert mean, expert std), called
    /// in episode then step order.
    pub fn build(&self, mut row: impl FnMut(usize, usize) -> (Vec<f32>, Vec<f32>, Vec<f32>)) -> Dataset {
        let mut s = Steps::default();
        let mut episodes = Vec::with_capacity(self.episodes);
        for e in 0..self.episodes {
            for t in 0..self.len {
                let (obs, mean, std) = row(e, t);
                assert!(obs.len() == self.obs_dim && mean.len() == self.act_dim && std.len() == self.act_dim, "row sizes");
                s.obs.extend(obs);
                s.action.extend_from_slice(&mean);
                s.expert_mean.extend(mean);
                s.expert_std.extend(std);
                s.episode.push(e as i32);
                s.step.push(t as i32);
                s.reward.push(0.0);
                s.cmd_speed.push(0.0);
                s.cmd_yaw_rate.push(0.0);
                s.start.push(self.start.to_string());
            }
            episodes.push(Episode {
                episode: e as i32, seed: e as i64, cmd_speed: 0.0, cmd_yaw_rate: 0.0, start: self.start.to_string(), length: self.len as i32,
                success: true, kept: true, drop_reason: String::new(), angle_error_deg: 0.0, position_error_mm: 0.0,
                forward_speed_mm_s: 0.0, yaw_rate_rad_s: 0.0, episode_return: 0.0,
                split: if e + self.heldout >= self.episodes { "val_seed".into() } else { "train".into() },
            });
        }
        let summary = Summary {
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            obs_layout: vec![ObsField { name: "sines".into(), size: self.obs_dim, doc: self.obs_doc.into() }],
            act_layout: vec![ObsField { name: "action".into(), size: self.act_dim, doc: "the test teacher's action".into() }],
            control_dt: self.control_dt,
            episodes_run: self.episodes,
            episodes_kept: self.episodes,
            dropped: Default::default(),
            steps: self.episodes * self.len,
            data_source: self.data_source.into(),
        };
        Dataset { summary, steps: s, episodes }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Dataset {
        let (obs_dim, act_dim) = (3, 2);
        let mut s = Steps::default();
        for (ep, len) in [(0, 3), (2, 2)] {
            for t in 0..len {
                s.episode.push(ep);
                s.step.push(t);
                s.obs.extend([t as f32, 1.0, -1.0]);
                s.expert_mean.extend([0.1, 0.2]);
                s.expert_std.extend([0.05, 0.05]);
                s.action.extend([0.1, 0.2]);
                s.reward.push(1.0);
                s.cmd_speed.push(20.0);
                s.cmd_yaw_rate.push(0.0);
                s.start.push("rest".into());
            }
        }
        let ep = |episode, kept: bool| Episode {
            episode, seed: 7, cmd_speed: 20.0, cmd_yaw_rate: 0.0, start: "rest".into(), length: 3, success: kept, kept,
            drop_reason: if kept { String::new() } else { "flipped".into() }, angle_error_deg: 3.0, position_error_mm: 0.2,
            forward_speed_mm_s: 19.0, yaw_rate_rad_s: 0.01, episode_return: 3.0, split: if episode == 2 { "val_seed".into() } else { "train".into() },
        };
        let summary = Summary {
            obs_dim, act_dim,
            obs_layout: vec![ObsField { name: "a".into(), size: 2, doc: "x".into() }, ObsField { name: "b".into(), size: 1, doc: "y".into() }],
            act_layout: vec![ObsField { name: "joints".into(), size: 1, doc: "x".into() }, ObsField { name: "adhesion".into(), size: 1, doc: "y".into() }],
            control_dt: 0.002, episodes_run: 3, episodes_kept: 2, dropped: [("flipped".to_string(), 1)].into(), steps: 5, data_source: "test".into(),
        };
        Dataset { summary, steps: s, episodes: vec![ep(0, true), ep(1, false), ep(2, true)] }
    }

    #[test]
    fn round_trip_and_spans() {
        let d = tempfile::tempdir().unwrap();
        let data = tiny();
        data.write(d.path()).unwrap();
        let back = Dataset::read(d.path()).unwrap();
        assert_eq!(back.steps, data.steps);
        assert_eq!(back.episodes, data.episodes);
        assert_eq!(back.summary, data.summary);
        assert_eq!(back.steps.episode_spans(), [(0, 3), (3, 2)]);
    }

    #[test]
    fn bad_data_names_file_row_and_column() {
        let d = tempfile::tempdir().unwrap();
        let mut data = tiny();
        data.steps.step[4] = 5;
        data.write(d.path()).unwrap();
        let e = format!("{:#}", Dataset::read(d.path()).unwrap_err());
        assert!(e.ends_with("steps.parquet: row 4, column `step`: 5 (expected 1: steps must be contiguous per episode)"), "{e}");
        let mut data = tiny();
        data.steps.expert_std[3] = 0.0;
        data.write(d.path()).unwrap();
        let e = format!("{:#}", Dataset::read(d.path()).unwrap_err());
        assert!(e.ends_with("row 1, column `expert_std`[1]: must be positive"), "{e}");
        let mut data = tiny();
        data.summary.obs_dim = 4;
        assert!(data.write(d.path()).is_err());
        tiny().write(d.path()).unwrap();
        let e = format!("{:#}", read_steps(&d.path().join("steps.parquet"), 4, 2).unwrap_err());
        assert!(e.contains("column `obs` has width 3, summary.json says 4"), "{e}");
    }
}
