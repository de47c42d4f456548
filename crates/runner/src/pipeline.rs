//! `pipeline.yaml`: the file model, profile and `-S` overrides, and validation with errors that
//! name the file, line and column.
//!
//! ```yaml
//! version: 1
//! default_profile: demo
//! stages:
//!   il:
//!     desc: imitation learning (paper Sec. 3.2)
//!     bin: il                      # a cargo binary of this workspace (or `cmd: [...]` + `code: [...]`)
//!     deps: [connectome, rollouts]
//!     params: {lr: 1.0e-4}         # each with a comment naming the paper's section
//!     matrix: {model: [flygm, mlp], seed: [1, 2]}
//!     env: [flygym]                # environment facts beyond the automatic ones
//!     publish: figures             # copy outputs there after a run
//!     resources: {cpus: 2, mem: 6G}  # what a Slurm job of it asks for (never in a key)
//!     ranges: {lr: (0, inf)}       # each number's valid range (crate::range; never in a key)
//!     experiments: true            # also reads the named experiments' results (crate::experiment_inputs)
//! executor: {kind: local}          # or slurm (see [`crate::executor`])
//! profiles:
//!   toy: {il.lr: 1.0e-3, il.matrix.seed: [1], connectome.deps: [synthetic]}
//! ```

pub use crate::config_error::{ConfigError, Span};
use crate::config_error::yaml_message;
use crate::executor::ExecutorConfig;
use crate::experiment::Experiment;
use crate::range::{self, Range, Violation};
use crate::value::Value;
use indexmap::IndexMap;
use serde::Deserialize;
use serde_saphyr::Spanned;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// The parameter a stage with `experiments: true` gets (see [`crate::experiment_inputs`]); as a
/// stage key it is never a parameter name.
pub const EXPERIMENTS_PARAM: &str = "experiments";

/// The current `version:` of the pipeline file format.
pub const FILE_VERSION: u32 = 1;

/// How a stage is started.
#[derive(Debug, Clone, PartialEq)]
pub enum Exec {
    /// A binary of this cargo workspace, found in `target/release/`.
    Bin(String),
    /// Any command; its code identity is the content of the files listed in `code`.
    Cmd(Vec<String>),
}

/// One stage after profile and overrides were applied.
#[derive(Debug, Clone)]
pub struct Stage {
    /// Stage name.
    pub name: String,
    /// One-line description.
    pub desc: String,
    /// How it runs.
    pub exec: Exec,
    /// Extra files or folders (relative to the project) whose content is part of its code identity.
    pub code: Vec<String>,
    /// Upstream stages.
    pub deps: Vec<String>,
    /// Resolved parameters.
    pub params: BTreeMap<String, Value>,
    /// The valid range of each numeric parameter (its `ranges:` block), checked on load.
    pub ranges: Vec<ParamRange>,
    param_spans: BTreeMap<String, Span>,
    /// Matrix axes in file order with their values.
    pub matrix: Vec<(String, Vec<Value>)>,
    /// Environment facts declared to enter its key.
    pub env: Vec<String>,
    /// Folder (relative to the project) its outputs are published to after a run.
    pub publish: Option<String>,
    /// Whether the stage is part of the pipeline in this profile (`enabled: false` drops it).
    pub enabled: bool,
    /// Its `resources:` mapping, laid over the executor's defaults by [`Pipeline::resources`].
    pub resources: BTreeMap<String, Value>,
    resources_span: Span,
    /// `experiments: true`: the stage also gets the named experiments (parameter `experiments`)
    /// and their instances found in the cache (inputs `experiment:NAME`), see
    /// [`crate::experiment_inputs`].
    pub experiments: bool,
    /// Where the stage is declared.
    pub span: Span,
    deps_spans: Vec<Span>,
    matrix_span: Span,
}

/// One entry of a stage's `ranges:` block: the numbers at `path` (a parameter, a dotted path
/// into one, or a matrix axis) must lie in `range`.
#[derive(Debug, Clone)]
pub struct ParamRange {
    /// Dotted path: `train.lr`, `hidden` (every element of a list), `seed` (a matrix axis).
    pub path: String,
    /// The interval.
    pub range: Range,
    /// Where it is declared.
    pub span: Span,
}

/// A parsed, validated pipeline for one profile.
#[derive(Debug, Clone)]
pub struct Pipeline {
    /// Path of `pipeline.yaml`.
    pub file: PathBuf,
    /// Project root (the folder holding `pipeline.yaml`).
    pub root: PathBuf,
    /// Profile in force.
    pub profile: String,
    /// Every profile the file declares.
    pub profiles: Vec<String>,
    /// The file's `default_profile`, if it sets one.
    pub default_profile: Option<String>,
    /// Stages in file order.
    pub stages: Vec<Stage>,
    /// The `executor:` block after profile and overrides.
    pub executor: ExecutorConfig,
    /// The named experiment overlaid on the profile (`flypipe -e NAME`), if any.
    pub experiment: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    version: Spanned<u32>,
    #[serde(default)]
    default_profile: Option<Spanned<String>>,
    stages: IndexMap<String, Spanned<RawStage>>,
    #[serde(default)]
    executor: Option<Spanned<IndexMap<String, Spanned<Value>>>>,
    #[serde(default)]
    profiles: IndexMap<String, Spanned<IndexMap<String, Spanned<Value>>>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStage {
    #[serde(default)]
    desc: Option<String>,
    #[serde(default)]
    bin: Option<Spanned<String>>,
    #[serde(default)]
    cmd: Option<Spanned<Vec<String>>>,
    #[serde(default)]
    code: Vec<String>,
    #[serde(default)]
    deps: Vec<Spanned<String>>,
    #[serde(default)]
    params: IndexMap<String, Spanned<Value>>,
    #[serde(default)]
    matrix: Option<Spanned<IndexMap<String, Spanned<Vec<Value>>>>>,
    #[serde(default)]
    env: Vec<String>,
    #[serde(default)]
    publish: Option<Spanned<String>>,
    #[serde(default)]
    enabled: Option<bool>,
    #[serde(default)]
    resources: Option<Spanned<IndexMap<String, Spanned<Value>>>>,
    #[serde(default)]
    ranges: IndexMap<String, Spanned<String>>,
    #[serde(default)]
    experiments: Option<bool>,
}

impl Pipeline {
    /// Reads `file`, applies `profile` (or the file's default) and `-S` overrides, and validates.
    pub fn load(file: &Path, profile: Option<&str>, overrides: &[String]) -> Result<Pipeline, ConfigError> {
        Pipeline::load_with(file, profile, None, overrides)
    }

    /// [`Pipeline::load`] with a named experiment overlaid on the profile (its overrides after the
    /// profile's, before `-S`).
    pub fn load_with(file: &Path, profile: Option<&str>, experiment: Option<&Experiment>, overrides: &[String]) -> Result<Pipeline, ConfigError> {
        let name = file.display().to_string();
        let text = std::fs::read_to_string(file)
            .map_err(|e| ConfigError { file: name.clone(), span: None, message: format!("cannot read: {e}") })?;
        Pipeline::parse_with(&text, &name, file, profile, experiment, overrides)
    }

    /// Like [`Pipeline::load`], from text (`name` is used in messages).
    pub fn parse(text: &str, name: &str, file: &Path, profile: Option<&str>, overrides: &[String]) -> Result<Pipeline, ConfigError> {
        Pipeline::parse_with(text, name, file, profile, None, overrides)
    }

    /// [`Pipeline::parse`] with a named experiment (see [`Pipeline::load_with`]).
    pub fn parse_with(text: &str, name: &str, file: &Path, profile: Option<&str>, experiment: Option<&Experiment>, overrides: &[String]) -> Result<Pipeline, ConfigError> {
        if let (Some(e), Some(p), Some(ep)) = (experiment, profile, experiment.and_then(|e| e.profile.as_deref())) {
            if p != ep {
                return Err(ConfigError { file: e.file.clone(), span: None, message: format!("experiment `{}` runs on profile `{ep}`, and -p `{p}` was given", e.name) });
            }
        }
        let profile = profile.or(experiment.and_then(|e| e.profile.as_deref()));
        let err = |span: Option<Span>, message: String| ConfigError { file: name.to_string(), span, message };
        let raw: RawFile = serde_saphyr::from_str(text).map_err(|e| {
            let span = e.location().map(|l| Span { line: l.line(), col: l.column() });
            err(span, yaml_message(&e))
        })?;
        if raw.version.value != FILE_VERSION {
            return Err(err(Some((&raw.version).into()), format!("version {} is not supported (this flypipe reads version {FILE_VERSION})", raw.version.value)));
        }
        let mut stages = Vec::new();
        for (sname, rs) in &raw.stages {
            stages.push(convert_stage(sname, rs).map_err(|(span, m)| err(Some(span), m))?);
        }
        inherit_reference_ranges(&mut stages);
        let mut executor = ExecutorConfig::default();
        if let Some(block) = &raw.executor {
            for (k, v) in &block.value {
                executor.set(k, &v.value).map_err(|m| err(Some(v.into()), format!("executor: {m}")))?;
            }
        }
        let profiles: Vec<String> = raw.profiles.keys().cloned().collect();
        let profile = match profile.map(str::to_string).or_else(|| raw.default_profile.as_ref().map(|p| p.value.clone())) {
            Some(p) => p,
            None if raw.profiles.is_empty() => "default".to_string(),
            None => return Err(err(None, "no profile given and no `default_profile` set".into())),
        };
        if !(raw.profiles.is_empty() && profile == "default") {
            let Some(overs) = raw.profiles.get(&profile) else {
                let span = raw.default_profile.as_ref().filter(|p| p.value == profile).map(Span::from);
                return Err(err(span, format!("unknown profile `{profile}` (declared: {})", profiles.join(", "))));
            };
            for (key, v) in &overs.value {
                if let Some(path) = key.strip_prefix("executor.") {
                    executor.set(path, &v.value).map_err(|m| err(Some(v.into()), format!("`{key}`: {m}")))?;
                    continue;
                }
                apply_override(&mut stages, key, v.value.clone(), Some(v.into())).map_err(|(span, m)| err(span, m))?;
            }
        }
        if let Some(e) = experiment {
            let eerr = |span: Span, m: String| ConfigError { file: e.file.clone(), span: Some(span), message: m };
            for (key, v, span) in &e.overrides {
                if let Some(path) = key.strip_prefix("executor.") {
                    executor.set(path, v).map_err(|m| eerr(*span, format!("`{key}`: {m}")))?;
                    continue;
                }
                apply_override(&mut stages, key, v.clone(), Some(*span)).map_err(|(_, m)| eerr(*span, m))?;
            }
        }
        for o in overrides {
            let (key, val) = o
                .split_once('=')
                .ok_or_else(|| ConfigError { file: "-S".into(), span: None, message: format!("`{o}`: expected STAGE.KEY=VALUE") })?;
            let v = Value::parse_cli(val).map_err(|m| ConfigError { file: "-S".into(), span: None, message: m })?;
            if let Some(path) = key.strip_prefix("executor.") {
                executor.set(path, &v).map_err(|m| ConfigError { file: "-S".into(), span: None, message: format!("`{o}`: {m}") })?;
                continue;
            }
            apply_override(&mut stages, key, v, None)
                .map_err(|(_, m)| ConfigError { file: "-S".into(), span: None, message: format!("`{o}`: {m}") })?;
        }
        // Disabled stages leave the pipeline; nothing enabled may depend on them.
        let disabled: Vec<String> = stages.iter().filter(|s| !s.enabled).map(|s| s.name.clone()).collect();
        stages.retain(|s| s.enabled);
        for s in &stages {
            for (d, span) in s.deps.iter().zip(&s.deps_spans) {
                if disabled.contains(d) {
                    return Err(err(Some(*span), format!("stage `{}` depends on `{d}`, which is disabled in profile `{profile}`", s.name)));
                }
            }
        }
        let root = project_root(file);
        let default_profile = raw.default_profile.as_ref().map(|p| p.value.clone());
        for s in &stages {
            executor.resources.with(&s.resources).map_err(|m| err(Some(s.resources_span), format!("stage `{}`: resources: {m}", s.name)))?;
        }
        let experiment = experiment.map(|e| e.name.clone());
        let p = Pipeline { file: file.to_path_buf(), root, profile, profiles, default_profile, stages, executor, experiment };
        let mut p = p;
        resolve_references(&mut p.stages).map_err(|(span, m)| err(Some(span), m))?;
        for s in &p.stages {
            s.check_ranges().map_err(|(span, m)| err(Some(span), m))?;
        }
        p.validate_graph().map_err(|(span, m)| err(Some(span), m))?;
        Ok(p)
    }

    /// The stage called `name`.
    pub fn stage(&self, name: &str) -> Option<&Stage> {
        self.stages.iter().find(|s| s.name == name)
    }

    /// What a job of `stage` asks of the cluster: the executor's defaults with the stage's
    /// `resources:` laid over them (checked when the file was read).
    pub fn resources(&self, stage: &Stage) -> crate::executor::JobResources {
        self.executor.resources.with(&stage.resources).expect("resources are checked when the pipeline is read")
    }

    /// Index of the stage called `name`.
    pub fn stage_index(&self, name: &str) -> Option<usize> {
        self.stages.iter().position(|s| s.name == name)
    }

    fn validate_graph(&self) -> Result<(), (Span, String)> {
        for s in &self.stages {
            for (d, span) in s.deps.iter().zip(&s.deps_spans) {
                if self.stage(d).is_none() {
                    return Err((*span, format!("stage `{}` depends on unknown stage `{d}` (stages: {})", s.name, self.names().join(", "))));
                }
                if d == &s.name {
                    return Err((*span, format!("stage `{}` depends on itself", s.name)));
                }
            }
        }
        // Cycle detection: depth-first search with colours; report the edge that closes the cycle.
        let idx: HashMap<&str, usize> = self.stages.iter().enumerate().map(|(i, s)| (s.name.as_str(), i)).collect();
        let mut colour = vec![0u8; self.stages.len()];
        let mut path = Vec::new();
        fn visit(p: &Pipeline, i: usize, idx: &HashMap<&str, usize>, colour: &mut [u8], path: &mut Vec<usize>) -> Result<(), (Span, String)> {
            colour[i] = 1;
            path.push(i);
            let s = &p.stages[i];
            for (d, span) in s.deps.iter().zip(&s.deps_spans) {
                let j = idx[d.as_str()];
                if colour[j] == 1 {
                    let start = path.iter().position(|&k| k == j).unwrap_or(0);
                    let mut names: Vec<&str> = path[start..].iter().map(|&k| p.stages[k].name.as_str()).collect();
                    names.push(&p.stages[j].name);
                    return Err((*span, format!("dependency cycle: {}", names.join(" -> "))));
                }
                if colour[j] == 0 {
                    visit(p, j, idx, colour, path)?;
                }
            }
            path.pop();
            colour[i] = 2;
            Ok(())
        }
        for i in 0..self.stages.len() {
            if colour[i] == 0 {
                visit(self, i, &idx, &mut colour, &mut path)?;
            }
        }
        // Every matrix instance must find the upstream instances it needs.
        for s in &self.stages {
            for d in &s.deps {
                let ds = self.stage(d).expect("checked above");
                for (axis, values) in &s.matrix {
                    if let Some((_, dvalues)) = ds.matrix.iter().find(|(a, _)| a == axis) {
                        if let Some(v) = values.iter().find(|v| !dvalues.contains(v)) {
                            return Err((s.matrix_span, format!(
                                "stage `{}` has {axis}={v} but its dependency `{d}` has no instance with {axis}={v} ({axis} takes {})",
                                s.name, join_values(dvalues)
                            )));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    fn names(&self) -> Vec<String> {
        self.stages.iter().map(|s| s.name.clone()).collect()
    }
}

/// Joins values for messages: `1, 2, 3`.
pub fn join_values(v: &[Value]) -> String {
    v.iter().map(Value::to_string).collect::<Vec<_>>().join(", ")
}

const STAGE_KEYS: &[&str] = &["desc", "bin", "cmd", "code", "deps", "params", "matrix", "env", "publish", "enabled", "resources", "ranges", "experiments"];

fn convert_stage(name: &str, rs: &Spanned<RawStage>) -> Result<Stage, (Span, String)> {
    let span = Span::from(rs);
    let r = &rs.value;
    if name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
        return Err((span, format!("stage name `{name}`: use letters, digits, `_` and `-`")));
    }
    let exec = match (&r.bin, &r.cmd) {
        (Some(b), None) => Exec::Bin(b.value.clone()),
        (None, Some(c)) if !c.value.is_empty() => {
            if r.code.is_empty() {
                return Err((c.into(), format!("stage `{name}`: a `cmd` stage must list its source files in `code` (they are its code identity)")));
            }
            Exec::Cmd(c.value.clone())
        }
        (None, Some(c)) => return Err((c.into(), format!("stage `{name}`: `cmd` is empty"))),
        (Some(b), Some(_)) => return Err((b.into(), format!("stage `{name}`: give `bin` or `cmd`, not both"))),
        (None, None) => return Err((span, format!("stage `{name}`: needs `bin` (a workspace binary) or `cmd`"))),
    };
    let mut params = BTreeMap::new();
    for (k, v) in &r.params {
        if k.contains('.') || STAGE_KEYS.contains(&k.as_str()) {
            return Err((v.into(), format!("stage `{name}`: `{k}` cannot be a parameter name")));
        }
        params.insert(k.clone(), v.value.clone());
    }
    let mut matrix = Vec::new();
    let matrix_span = r.matrix.as_ref().map(Span::from).unwrap_or(span);
    if let Some(m) = &r.matrix {
        for (axis, values) in &m.value {
            check_axis_values(name, axis, &values.value).map_err(|msg| (Span::from(values), msg))?;
            if params.contains_key(axis) {
                return Err((values.into(), format!("stage `{name}`: `{axis}` is both a parameter and a matrix axis")));
            }
            matrix.push((axis.clone(), values.value.clone()));
        }
    }
    let mut ranges = Vec::new();
    for (path, text) in &r.ranges {
        let span = Span::from(text);
        let range = Range::parse(&text.value).map_err(|m| (span, format!("stage `{name}`: ranges: `{path}`: {m}")))?;
        let head = path.split('.').next().unwrap_or_default();
        if !params.contains_key(head) && !matrix.iter().any(|(a, _)| a == path) {
            return Err((span, format!("stage `{name}`: ranges: `{path}` names no parameter or matrix axis")));
        }
        ranges.push(ParamRange { path: path.clone(), range, span });
    }
    if let Some(p) = &r.publish {
        if p.value.is_empty() || Path::new(&p.value).is_absolute() || p.value.split('/').any(|c| c == ".." || c.is_empty()) {
            return Err((p.into(), format!("stage `{name}`: `publish` must be a relative folder inside the project")));
        }
    }
    Ok(Stage {
        name: name.to_string(),
        desc: r.desc.clone().unwrap_or_default(),
        exec,
        code: r.code.clone(),
        deps: r.deps.iter().map(|d| d.value.clone()).collect(),
        deps_spans: r.deps.iter().map(Span::from).collect(),
        params,
        ranges,
        param_spans: r.params.iter().map(|(k, v)| (k.clone(), Span::from(v))).collect(),
        matrix,
        env: r.env.clone(),
        publish: r.publish.as_ref().map(|p| p.value.clone()),
        enabled: r.enabled.unwrap_or(true),
        resources: r.resources.as_ref().map(|m| m.value.iter().map(|(k, v)| (k.clone(), v.value.clone())).collect()).unwrap_or_default(),
        resources_span: r.resources.as_ref().map(Span::from).unwrap_or(span),
        experiments: r.experiments.unwrap_or(false),
        span,
        matrix_span,
    })
}

fn check_axis_values(stage: &str, axis: &str, values: &[Value]) -> Result<(), String> {
    if values.is_empty() {
        return Err(format!("stage `{stage}`: matrix axis `{axis}` has no values"));
    }
    for (i, v) in values.iter().enumerate() {
        if !matches!(v, Value::Int(_) | Value::Str(_) | Value::Bool(_)) {
            return Err(format!("stage `{stage}`: matrix axis `{axis}`: values must be integers, strings or booleans, found {} {v}", v.type_name()));
        }
        if values[..i].contains(v) {
            return Err(format!("stage `{stage}`: matrix axis `{axis}`: value {v} appears twice"));
        }
        if let Value::Str(s) = v {
            if s.is_empty() || s.contains([',', '=', '[', ']']) {
                return Err(format!("stage `{stage}`: matrix axis `{axis}`: value `{s}` may not be empty or contain , = [ ]"));
            }
        }
    }
    Ok(())
}

/// The project root of a pipeline file: the folder holding it (`.` for a bare file name).
pub fn project_root(file: &Path) -> PathBuf {
    match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Applies one `stage.key: value` override; `span` is its place in a profile (None for `-S`).
fn apply_override(stages: &mut [Stage], key: &str, v: Value, span: Option<Span>) -> Result<(), (Option<Span>, String)> {
    let names: Vec<String> = stages.iter().map(|s| s.name.clone()).collect();
    // What a `${STAGE.KEY}` reference currently stands for (an override of a referencing
    // parameter is checked against the referenced value's type).
    let snapshot: Vec<(String, BTreeMap<String, Value>)> = stages.iter().map(|s| (s.name.clone(), s.params.clone())).collect();
    let (sname, rest) = key.split_once('.').ok_or_else(|| (span, format!("`{key}`: expected STAGE.PARAM, STAGE.matrix.AXIS or STAGE.deps")))?;
    let stage = stages
        .iter_mut()
        .find(|s| s.name == sname)
        .ok_or_else(|| (span, format!("`{key}`: unknown stage `{sname}` (stages: {})", names.join(", "))))?;
    if let Some(axis) = rest.strip_prefix("matrix.") {
        let axes: Vec<String> = stage.matrix.iter().map(|(a, _)| a.clone()).collect();
        let slot = stage.matrix.iter_mut().find(|(a, _)| a == axis).ok_or_else(|| {
            (span, format!("`{key}`: stage `{sname}` has no matrix axis `{axis}` (axes: {})", if axes.is_empty() { "none".into() } else { axes.join(", ") }))
        })?;
        let values = match v {
            Value::List(l) => l,
            one @ (Value::Int(_) | Value::Str(_) | Value::Bool(_)) => vec![one],
            other => return Err((span, format!("`{key}`: expected a list of matrix values, found {} {other}", other.type_name()))),
        };
        check_axis_values(sname, axis, &values).map_err(|m| (span, m))?;
        slot.1 = values;
        return stage.check_ranges_under(axis).map_err(|m| (span, m));
    }
    if rest == "resources" {
        // A mapping merges field by field into the stage's own.
        let Value::Map(m) = v else { return Err((span, format!("`{key}`: expected a mapping of resources, found {} {v}", v.type_name()))) };
        stage.resources.extend(m);
        stage.resources_span = span.unwrap_or(stage.span);
        return Ok(());
    }
    if let Some(field) = rest.strip_prefix("resources.") {
        // Checked against the executor's defaults once every override is in.
        stage.resources.insert(field.to_string(), v);
        stage.resources_span = span.unwrap_or(stage.span);
        return Ok(());
    }
    if rest == "enabled" {
        let Value::Bool(b) = v else { return Err((span, format!("`{key}`: expected true or false"))) };
        stage.enabled = b;
        return Ok(());
    }
    if rest == "deps" {
        let Value::List(l) = v else { return Err((span, format!("`{key}`: expected a list of stage names"))) };
        let mut deps = Vec::new();
        for d in l {
            let Value::Str(d) = d else { return Err((span, format!("`{key}`: expected stage names, found {d}"))) };
            deps.push(d);
        }
        stage.deps_spans = vec![span.unwrap_or(stage.span); deps.len()];
        stage.deps = deps;
        return Ok(());
    }
    if STAGE_KEYS.contains(&rest) {
        return Err((span, format!("`{key}`: only parameters, `matrix.AXIS`, `resources` (or `resources.FIELD`), `deps` and `enabled` can be overridden")));
    }
    // A dotted path into a mapping parameter (`il.train.lr=1e-3` sets one key of `train`, as
    // `il.train={lr: 1e-3}` does).
    let (head, path) = match rest.split_once('.') {
        Some((h, p)) if !stage.params.contains_key(rest) => (h, Some(p)),
        _ => (rest, None),
    };
    let declared: Vec<String> = stage.params.keys().cloned().collect();
    let mut target = stage.params.get_mut(head).ok_or_else(|| {
        (span, format!("`{key}`: stage `{sname}` has no parameter `{head}` (parameters: {})", if declared.is_empty() { "none".into() } else { declared.join(", ") }))
    })?;
    let mut walked = format!("{sname}.{head}");
    for seg in path.into_iter().flat_map(|p| p.split('.')) {
        target = match target {
            Value::Map(m) => {
                if !m.contains_key(seg) {
                    let keys: Vec<&str> = m.keys().map(String::as_str).collect();
                    return Err((span, format!("`{key}`: `{walked}` has no key `{seg}` (keys: {})", keys.join(", "))));
                }
                m.get_mut(seg).expect("checked above")
            }
            other => return Err((span, format!("`{key}`: `{walked}` is {} {other}, not a mapping", other.type_name()))),
        };
        walked = format!("{walked}.{seg}");
    }
    *target = v.coerce_to(&type_prototype(target, &snapshot, 0)).map_err(|m| (span, format!("`{key}`: {m}")))?;
    stage.check_ranges_under(rest).map_err(|m| (span, m))
}

impl Stage {
    /// What the numbers at `r.path` (a parameter path or a matrix axis) make of range `r`.
    fn range_violation(&self, r: &ParamRange) -> Result<(), Violation> {
        if let Some((_, values)) = self.matrix.iter().find(|(a, _)| *a == r.path) {
            return range::check(&Value::List(values.clone()), &[], &r.range);
        }
        let parts: Vec<&str> = r.path.split('.').collect();
        match self.params.get(parts[0]) {
            Some(v) => range::check(v, &parts[1..], &r.range),
            None => Err(Violation::Missing),
        }
    }

    fn outside_message(&self, r: &ParamRange, x: &str) -> String {
        format!("`{}.{}`: {x} is outside its range {}", self.name, r.path, r.range)
    }

    /// After an override of `path`: a number it set outside a declared range (the override's
    /// place is the caller's to name; declaration errors wait for [`Stage::check_ranges`]).
    fn check_ranges_under(&self, path: &str) -> Result<(), String> {
        for r in self.ranges.iter().filter(|r| range::covers(&r.path, path) || range::covers(path, &r.path)) {
            if let Err(Violation::Outside(x)) = self.range_violation(r) {
                return Err(self.outside_message(r, &x));
            }
        }
        Ok(())
    }

    /// Every declared range against the final values: a number outside is named at the place
    /// of its parameter (or matrix), a range that names nothing or a non-number at its own.
    fn check_ranges(&self) -> Result<(), (Span, String)> {
        for r in &self.ranges {
            match self.range_violation(r) {
                Ok(()) => {}
                Err(Violation::Outside(x)) => {
                    let head = r.path.split('.').next().unwrap_or_default();
                    let at = self.param_spans.get(head).copied().unwrap_or(self.matrix_span);
                    return Err((at, self.outside_message(r, &x)));
                }
                Err(Violation::Missing) => return Err((r.span, format!("stage `{}`: ranges: `{}` names no parameter", self.name, r.path))),
                Err(Violation::NotNumeric(what)) => {
                    return Err((r.span, format!("stage `{}`: ranges: `{}` is {what}, not a number", self.name, r.path)))
                }
            }
        }
        Ok(())
    }
}

/// The value an override is type-checked against: `v` with every `${STAGE.KEY}` reference in it
/// (at any depth, following chains) replaced by what it names, so that an override gets the type
/// of the value a run would see.
fn type_prototype(v: &Value, snapshot: &[(String, BTreeMap<String, Value>)], depth: usize) -> Value {
    if depth > 16 {
        return Value::Null;
    }
    match (reference(v), v) {
        (Some((rs, rp)), _) => lookup(snapshot, rs, rp).map(|t| type_prototype(t, snapshot, depth + 1)).unwrap_or(Value::Null),
        (None, Value::Map(m)) => Value::Map(m.iter().map(|(k, x)| (k.clone(), type_prototype(x, snapshot, depth))).collect()),
        (None, Value::List(l)) => Value::List(l.iter().map(|x| type_prototype(x, snapshot, depth)).collect()),
        (None, other) => other.clone(),
    }
}

/// `"${STAGE.KEY}"` (or `${STAGE.KEY.SUBKEY}`): a parameter that takes another stage's parameter
/// value, so that values which must agree are written once. Resolved after every override.
fn reference(v: &Value) -> Option<(&str, &str)> {
    let Value::Str(s) = v else { return None };
    s.strip_prefix("${")?.strip_suffix('}')?.split_once('.')
}

/// The value at `path` (dotted, into mappings) of stage `stage`'s parameters.
fn lookup<'a>(stages: &'a [(String, BTreeMap<String, Value>)], stage: &str, path: &str) -> Option<&'a Value> {
    let (_, params) = stages.iter().find(|(n, _)| n == stage)?;
    let mut parts = path.split('.');
    let mut v = params.get(parts.next()?)?;
    for p in parts {
        let Value::Map(m) = v else { return None };
        v = m.get(p)?;
    }
    Some(v)
}

/// A parameter written as `${STAGE.KEY}` takes the ranges declared for what it names (re-rooted
/// at its own path), unless it declares its own; chains follow.
fn inherit_reference_ranges(stages: &mut [Stage]) {
    fn refs(v: &Value, at: &str, out: &mut Vec<(String, String, String)>) {
        if let Some((rs, rp)) = reference(v) {
            out.push((at.to_string(), rs.to_string(), rp.to_string()));
        } else if let Value::Map(m) = v {
            for (k, x) in m {
                refs(x, &format!("{at}.{k}"), out);
            }
        }
    }
    for _round in 0..4 {
        let mut added = Vec::new();
        for (i, s) in stages.iter().enumerate() {
            let mut found = Vec::new();
            for (k, v) in &s.params {
                refs(v, k, &mut found);
            }
            for (at, rs, rp) in found {
                let Some(t) = stages.iter().find(|t| t.name == rs) else { continue };
                for r in t.ranges.iter().filter(|r| range::covers(rp.as_str(), &r.path) || range::covers(&r.path, &rp)) {
                    let path = if r.path.len() > rp.len() { format!("{at}{}", &r.path[rp.len()..]) } else { at.clone() };
                    if !s.ranges.iter().any(|o| o.path == path) && !added.iter().any(|(j, o): &(usize, ParamRange)| *j == i && o.path == path) {
                        added.push((i, ParamRange { path, range: r.range.clone(), span: r.span }));
                    }
                }
            }
        }
        if added.is_empty() {
            return;
        }
        for (i, r) in added {
            stages[i].ranges.push(r);
        }
    }
}

/// Replaces every `${STAGE.KEY}` reference by the value it names (after the profile and every
/// override), following chains; an unknown target or a cycle is an error naming the parameter.
fn resolve_references(stages: &mut [Stage]) -> Result<(), (Span, String)> {
    fn walk(v: &mut Value, at: &str, snapshot: &[(String, BTreeMap<String, Value>)], span: Span) -> Result<bool, (Span, String)> {
        if let Some((rs, rp)) = reference(v) {
            let target = lookup(snapshot, rs, rp).ok_or_else(|| (span, format!("`{at}` refers to `{rs}.{rp}`, which is no parameter")))?;
            *v = target.clone();
            return Ok(true);
        }
        let mut changed = false;
        match v {
            Value::Map(m) => {
                for (k, x) in m.iter_mut() {
                    changed |= walk(x, &format!("{at}.{k}"), snapshot, span)?;
                }
            }
            Value::List(l) => {
                for x in l.iter_mut() {
                    changed |= walk(x, at, snapshot, span)?;
                }
            }
            _ => {}
        }
        Ok(changed)
    }
    for _round in 0..16 {
        let snapshot: Vec<(String, BTreeMap<String, Value>)> = stages.iter().map(|s| (s.name.clone(), s.params.clone())).collect();
        let mut changed = false;
        for s in stages.iter_mut() {
            let name = s.name.clone();
            let span = s.span;
            for (k, v) in s.params.iter_mut() {
                changed |= walk(v, &format!("{name}.{k}"), &snapshot, span)?;
            }
        }
        if !changed {
            return Ok(());
        }
    }
    Err((Span::default(), "parameter references form a cycle (or a chain longer than 16)".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Pipeline, ConfigError> {
        Pipeline::parse(text, "pipeline.yaml", Path::new("/p/pipeline.yaml"), None, &[])
    }

    const GOOD: &str = "version: 1\ndefault_profile: demo\nstages:\n  a:\n    bin: a\n    params: {lr: 1.0e-4, n: 3}\n    matrix: {seed: [1, 2]}\n  b:\n    bin: b\n    deps: [a]\n    matrix: {seed: [1, 2]}\nprofiles:\n  demo: {}\n  toy: {a.lr: 3.0e-4, a.matrix.seed: [1], b.matrix.seed: [1]}\n";

    #[test]
    fn profile_and_cli_overrides() {
        let p = Pipeline::parse(GOOD, "pipeline.yaml", Path::new("/p/pipeline.yaml"), Some("toy"), &["a.n=7".into()]).unwrap();
        let a = p.stage("a").unwrap();
        assert_eq!(a.params["lr"], Value::Float(3e-4));
        assert_eq!(a.params["n"], Value::Int(7));
        assert_eq!(a.matrix[0].1, vec![Value::Int(1)]);
        assert_eq!(parse(GOOD).unwrap().profile, "demo");
    }

    #[test]
    fn an_experiment_overlays_its_profile_before_the_command_line() {
        let e = |t: &str| crate::experiment::Experiment::parse(t, "x", "experiments/x.yaml").unwrap();
        let with = |x: &crate::experiment::Experiment, profile: Option<&str>, cli: &[&str]| {
            let cli: Vec<String> = cli.iter().map(|s| s.to_string()).collect();
            Pipeline::parse_with(GOOD, "pipeline.yaml", Path::new("/p/pipeline.yaml"), profile, Some(x), &cli)
        };
        let x = e("question: q\nprofile: toy\noverrides:\n  a.n: 9\n  a.matrix.seed: [2]\n  b.matrix.seed: [2]\n");
        let p = with(&x, None, &[]).unwrap();
        let a = p.stage("a").unwrap();
        assert_eq!(p.profile, "toy");
        assert_eq!((&a.params["lr"], &a.params["n"]), (&Value::Float(3e-4), &Value::Int(9)), "the profile's lr, the experiment's n");
        assert_eq!(a.matrix[0].1, vec![Value::Int(2)]);
        assert_eq!(crate::lockfile::file_name(&p), "pipeline.toy.x.lock");
        assert_eq!(with(&x, None, &["a.n=4"]).unwrap().stage("a").unwrap().params["n"], Value::Int(4), "-S comes last");
        assert_eq!(with(&x, Some("demo"), &[]).unwrap_err().to_string(), "experiments/x.yaml: experiment `x` runs on profile `toy`, and -p `demo` was given");
        let bad = e("question: q\noverrides:\n  a.n: fast\n  a.nope: 1\n");
        assert_eq!(with(&bad, None, &[]).unwrap_err().to_string(), "experiments/x.yaml:3:8: `a.n`: expected integer (like the default 3), found string fast");
        let bad = e("question: q\noverrides:\n  a.nope: 1\n");
        assert_eq!(with(&bad, None, &[]).unwrap_err().to_string(), "experiments/x.yaml:3:11: `a.nope`: stage `a` has no parameter `nope` (parameters: lr, n)");
        assert_eq!(crate::lockfile::file_name(&parse(GOOD).unwrap()), "pipeline.lock");
    }

    #[test]
    fn references_take_the_named_value_after_every_override() {
        let t = "version: 1\nstages:\n  a:\n    bin: a\n    params: {radius: 0.99}\n    ranges: {radius: \"(0, 1]\"}\n  b:\n    bin: b\n    params: {op: {target: \"${a.radius}\", n: 3}, same: \"${b.op.target}\"}\nprofiles:\n  demo: {}\n  low: {a.radius: 0.5}\n";
        let with = |profile: &str, cli: &[&str]| {
            let cli: Vec<String> = cli.iter().map(|s| s.to_string()).collect();
            Pipeline::parse(t, "pipeline.yaml", Path::new("/p/pipeline.yaml"), Some(profile), &cli)
        };
        let op = |p: &Pipeline| p.stage("b").unwrap().params["op"].clone();
        let target = |p: &Pipeline| match op(p) { Value::Map(m) => m["target"].clone(), _ => panic!() };
        assert_eq!(target(&with("demo", &[]).unwrap()), Value::Float(0.99));
        assert_eq!(with("demo", &[]).unwrap().stage("b").unwrap().params["same"], Value::Float(0.99), "a chain");
        assert_eq!(target(&with("low", &[]).unwrap()), Value::Float(0.5), "follows the profile");
        assert_eq!(target(&with("demo", &["a.radius=0.7"]).unwrap()), Value::Float(0.7), "follows -S");
        assert_eq!(target(&with("demo", &["b.op.target=0.3"]).unwrap()), Value::Float(0.3), "an explicit value wins");
        assert_eq!(
            with("demo", &["b.op.target=abc"]).unwrap_err().to_string(),
            "-S: `b.op.target=abc`: `b.op.target`: expected float (like the default 0.99), found string abc"
        );
        let bad = t.replace("${a.radius}", "${a.nope}");
        let e = Pipeline::parse(&bad, "pipeline.yaml", Path::new("/p/pipeline.yaml"), Some("demo"), &[]).unwrap_err();
        assert_eq!(e.to_string(), "pipeline.yaml:8:5: `b.op.target` refers to `a.nope`, which is no parameter");
        // A reference takes the range of what it names, for an override of either.
        assert_eq!(with("demo", &["b.op.target=2"]).unwrap_err().to_string(), "-S: `b.op.target=2`: `b.op.target`: 2.0 is outside its range (0, 1]");
        assert_eq!(with("demo", &["b.same=0"]).unwrap_err().to_string(), "-S: `b.same=0`: `b.same`: 0.0 is outside its range (0, 1]", "a chain");
        assert_eq!(with("demo", &["a.radius=1.5"]).unwrap_err().to_string(), "-S: `a.radius=1.5`: `a.radius`: 1.5 is outside its range (0, 1]");
    }

    #[test]
    fn dotted_paths_reach_into_mappings() {
        let t = "version: 1\nstages:\n  a:\n    bin: a\n    params: {n: 3, train: {lr: 1.0e-4, epochs: 3, sched: {kind: plateau}}}\n";
        let with = |o: &str| Pipeline::parse(t, "pipeline.yaml", Path::new("/p/pipeline.yaml"), None, &[o.into()]);
        let p = with("a.train.lr=0.5").unwrap();
        let Value::Map(train) = &p.stage("a").unwrap().params["train"] else { panic!("train is a mapping") };
        assert_eq!((&train["lr"], &train["epochs"]), (&Value::Float(0.5), &Value::Int(3)), "one key set, the others kept");
        let p = with("a.train.sched.kind=fixed").unwrap();
        let Value::Map(train) = &p.stage("a").unwrap().params["train"] else { panic!("train is a mapping") };
        assert_eq!(train["sched"], Value::Map([("kind".to_string(), Value::Str("fixed".into()))].into()));
        for (o, want) in [
            ("a.train.lr=abc", "-S: `a.train.lr=abc`: `a.train.lr`: expected float (like the default 1e-4), found string abc"),
            ("a.train.nope=1", "-S: `a.train.nope=1`: `a.train.nope`: `a.train` has no key `nope` (keys: epochs, lr, sched)"),
            ("a.n.x=1", "-S: `a.n.x=1`: `a.n.x`: `a.n` is integer 3, not a mapping"),
            ("a.m.x=1", "-S: `a.m.x=1`: `a.m.x`: stage `a` has no parameter `m` (parameters: n, train)"),
        ] {
            assert_eq!(with(o).unwrap_err().to_string(), want);
        }
    }

    #[test]
    fn numbers_outside_their_declared_range_are_refused_where_they_are_written() {
        let t = "version: 1\nstages:\n  a:\n    bin: a\n    params:\n      train: {lr: 1.0e-4, ema: 0.9}\n      hidden: [8, 8]\n    matrix: {seed: [1, 2]}\n    ranges:\n      train.lr: (0, inf)\n      train.ema: \"[0, 1)\"\n      hidden: \"[1, inf)\"\n      seed: \"[0, inf)\"\nprofiles:\n  demo: {}\n  bad: {a.train: {ema: 1.5}}\n";
        let load = |text: &str, profile: &str, cli: &[&str]| {
            let cli: Vec<String> = cli.iter().map(|s| s.to_string()).collect();
            Pipeline::parse(text, "pipeline.yaml", Path::new("/p/pipeline.yaml"), Some(profile), &cli).map_err(|e| e.to_string())
        };
        assert_eq!(load(t, "demo", &[]).unwrap().stage("a").unwrap().ranges.len(), 4);
        assert!(load(t, "demo", &["a.train.lr=3e-4", "a.hidden=[1, 2]", "a.matrix.seed=[0]"]).is_ok());
        for (cli, want) in [
            ("a.train={lr: -1}", "-S: `a.train={lr: -1}`: `a.train.lr`: -1.0 is outside its range (0, inf)"),
            ("a.train.lr=0", "-S: `a.train.lr=0`: `a.train.lr`: 0.0 is outside its range (0, inf)"),
            ("a.hidden=[8, 0]", "-S: `a.hidden=[8, 0]`: `a.hidden`: 0 is outside its range [1, inf)"),
            ("a.matrix.seed=[-1]", "-S: `a.matrix.seed=[-1]`: `a.seed`: -1 is outside its range [0, inf)"),
        ] {
            assert_eq!(load(t, "demo", &[cli]).unwrap_err(), want);
        }
        assert_eq!(load(t, "bad", &[]).unwrap_err(), "pipeline.yaml:16:18: `a.train.ema`: 1.5 is outside its range [0, 1)", "a profile's entry");
        let e = crate::experiment::Experiment::parse("question: q\noverrides:\n  a.train.lr: -2\n", "x", "experiments/x.yaml").unwrap();
        let err = Pipeline::parse_with(t, "pipeline.yaml", Path::new("/p/pipeline.yaml"), Some("demo"), Some(&e), &[]).unwrap_err();
        assert_eq!(err.to_string(), "experiments/x.yaml:3:15: `a.train.lr`: -2.0 is outside its range (0, inf)", "an experiment's entry");
        for (from, to, want) in [
            ("lr: 1.0e-4", "lr: -1.0e-4", "pipeline.yaml:6:14: `a.train.lr`: -1e-4 is outside its range (0, inf)"),
            ("train.lr: (0, inf)", "train.lr: (0, 1", "pipeline.yaml:10:17: stage `a`: ranges: `train.lr`: range `(0, 1`: it must end with `]` or `)` (write it like `[0, 1]`, `(0, inf)` or `[1, inf)`)"),
            ("train.lr: (0, inf)", "train.lrr: (0, inf)", "pipeline.yaml:10:18: stage `a`: ranges: `train.lrr` names no parameter"),
            ("train.lr: (0, inf)", "tran.lr: (0, inf)", "pipeline.yaml:10:16: stage `a`: ranges: `tran.lr` names no parameter or matrix axis"),
            ("hidden: [8, 8]", "hidden: [8, x]", "pipeline.yaml:12:15: stage `a`: ranges: `hidden` is string x, not a number"),
        ] {
            assert_eq!(load(&t.replace(from, to), "demo", &[]).unwrap_err(), want);
        }
        assert!(load(t, "demo", &["a.ranges={}"]).unwrap_err().contains("only parameters"), "ranges are not overridable");
    }

    #[test]
    fn cli_override_type_error() {
        let e = Pipeline::parse(GOOD, "pipeline.yaml", Path::new("/p/pipeline.yaml"), None, &["a.lr=fast".into()]).unwrap_err();
        assert_eq!(e.to_string(), "-S: `a.lr=fast`: `a.lr`: expected float (like the default 1e-4), found string fast");
    }

    #[test]
    fn yaml_errors_carry_line_and_column() {
        for (text, want) in [
            (
                "version: 1\nstages:\n  a:\n    bin: a\n    dpes: [b]\n",
                "pipeline.yaml:5:5: unknown field `dpes`, expected one of desc, bin, cmd, code, deps, params, matrix, env, publish, enabled, resources, ranges, experiments",
            ),
            ("version: 1\nstages:\n  a:\n    bin: a\n    deps: 3\n", "pipeline.yaml:5:11: expected sequence start"),
            ("version: one\nstages: {}\n", "pipeline.yaml:1:10: invalid u32"),
            ("version: 1\nstages:\n  a:\n    bin: a\n   deps: [b]\n", "pipeline.yaml:5:4: while parsing a block mapping, did not find expected key"),
        ] {
            assert_eq!(parse(text).unwrap_err().to_string(), want);
        }
    }

    #[test]
    fn disabled_stages_leave_the_graph() {
        let t = "version: 1\nstages:\n  fetch:\n    bin: f\n    enabled: false\n  synth:\n    bin: s\n  build:\n    bin: b\n    deps: [synth]\nprofiles:\n  demo: {}\n  paper: {fetch.enabled: true, synth.enabled: false, build.deps: [fetch]}\n";
        let demo = Pipeline::parse(t, "pipeline.yaml", Path::new("p.yaml"), Some("demo"), &[]).unwrap();
        assert_eq!(demo.names(), ["synth", "build"]);
        let paper = Pipeline::parse(t, "pipeline.yaml", Path::new("p.yaml"), Some("paper"), &[]).unwrap();
        assert_eq!(paper.names(), ["fetch", "build"]);
        let e = Pipeline::parse(t, "pipeline.yaml", Path::new("p.yaml"), Some("demo"), &["build.deps=[fetch]".into()]).unwrap_err();
        assert_eq!(e.to_string(), "pipeline.yaml:9:5: stage `build` depends on `fetch`, which is disabled in profile `demo`");
    }

    #[test]
    fn executor_and_resources_from_file_profile_and_cli() {
        let t = "version: 1\nexecutor:\n  kind: local\n  resources: {cpus: 1, mem: 2G}\nstages:\n  a:\n    bin: a\n    resources: {cpus: 2}\n  b:\n    bin: b\nprofiles:\n  demo: {}\n  paper: {executor.kind: slurm, a.resources: {gpus: 1, mem: 64G}, b.resources.time: \"4:00:00\"}\n";
        let demo = Pipeline::parse(t, "pipeline.yaml", Path::new("p.yaml"), Some("demo"), &[]).unwrap();
        assert_eq!(demo.executor.kind, crate::executor::ExecutorKind::Local);
        let a = demo.resources(demo.stage("a").unwrap());
        assert_eq!((a.cpus, a.gpus, a.mem.as_deref()), (2, 0, Some("2G")));
        let paper = Pipeline::parse(t, "pipeline.yaml", Path::new("p.yaml"), Some("paper"), &["executor.slurm.poll_s=5".into(), "b.resources.cpus=4".into()]).unwrap();
        assert_eq!(paper.executor.kind, crate::executor::ExecutorKind::Slurm);
        assert_eq!(paper.executor.slurm.poll_s, 5.0);
        let (a, b) = (paper.resources(paper.stage("a").unwrap()), paper.resources(paper.stage("b").unwrap()));
        assert_eq!((a.cpus, a.gpus, a.mem.as_deref()), (2, 1, Some("64G")));
        assert_eq!((b.cpus, b.time.as_deref(), b.mem.as_deref()), (4, Some("4:00:00"), Some("2G")));
        // Errors name the place: the file's line, the profile's entry, the -S override.
        let bad = t.replace("resources: {cpus: 2}", "resources: {cpus: 2, mem: lots}");
        assert_eq!(Pipeline::parse(&bad, "pipeline.yaml", Path::new("p.yaml"), Some("demo"), &[]).unwrap_err().to_string(),
            "pipeline.yaml:8:16: stage `a`: resources: `mem`: `lots` is not a Slurm memory size (an integer with an optional K, M, G or T suffix, like 6G)");
        let e = Pipeline::parse(t, "pipeline.yaml", Path::new("p.yaml"), Some("demo"), &["executor.kind=k8s".into()]).unwrap_err();
        assert_eq!(e.to_string(), "-S: `executor.kind=k8s`: unknown executor `k8s` (executors: local, slurm)");
        let e = Pipeline::parse(&t.replace("kind: local", "kind: lokal"), "pipeline.yaml", Path::new("p.yaml"), Some("demo"), &[]).unwrap_err();
        assert_eq!(e.to_string(), "pipeline.yaml:3:9: executor: unknown executor `lokal` (executors: local, slurm)");
    }

    #[test]
    fn matrix_mismatch_between_stages_is_an_error() {
        let t = GOOD.replace("b:\n    bin: b\n    deps: [a]\n    matrix: {seed: [1, 2]}", "b:\n    bin: b\n    deps: [a]\n    matrix: {seed: [1, 3]}");
        let e = parse(&t).unwrap_err();
        assert_eq!(e.span.unwrap().line, 11, "{e}");
        assert!(e.message.contains("seed=3"), "{e}");
    }
}
