//! The instance graph: each stage expanded over its matrix, each instance wired to the upstream
//! instances whose shared matrix values agree, in topological order; and instance selectors
//! (`il`, `il[model=flygm]`, `il[model=flygm,seed=1]`).

use crate::pipeline::{join_values, Pipeline};
use crate::value::Value;
use anyhow::{bail, Result};
use std::collections::BTreeMap;

/// One stage instance.
#[derive(Debug, Clone)]
pub struct Instance {
    /// Index of its stage in [`Pipeline::stages`].
    pub stage: usize,
    /// `stage` or `stage[axis=value,...]` in the stage's axis order.
    pub name: String,
    /// Matrix values in axis order.
    pub matrix: Vec<(String, Value)>,
    /// Upstream instances (indices into [`Graph::instances`]).
    pub deps: Vec<usize>,
}

impl Instance {
    /// Matrix values as a sorted map (the form used in keys and job files).
    pub fn matrix_map(&self) -> BTreeMap<String, Value> {
        self.matrix.iter().cloned().collect()
    }
}

/// The pipeline expanded into instances, topologically sorted (dependencies first, file order
/// otherwise).
#[derive(Debug, Clone)]
pub struct Graph {
    /// The validated pipeline.
    pub pipeline: Pipeline,
    /// Instances, dependencies before dependents.
    pub instances: Vec<Instance>,
}

/// Formats an instance name.
pub fn instance_name(stage: &str, matrix: &[(String, Value)]) -> String {
    if matrix.is_empty() {
        stage.to_string()
    } else {
        let parts: Vec<String> = matrix.iter().map(|(a, v)| format!("{a}={v}")).collect();
        format!("{stage}[{}]", parts.join(","))
    }
}

impl Graph {
    /// Expands `pipeline` into instances.
    pub fn new(pipeline: Pipeline) -> Graph {
        // Stage order: a topological sort that keeps file order among independent stages.
        let n = pipeline.stages.len();
        let mut order = Vec::with_capacity(n);
        let mut placed = vec![false; n];
        while order.len() < n {
            let next = (0..n)
                .find(|&i| !placed[i] && pipeline.stages[i].deps.iter().all(|d| placed[pipeline.stage_index(d).expect("validated")]))
                .expect("pipeline validated acyclic");
            placed[next] = true;
            order.push(next);
        }
        let mut instances: Vec<Instance> = Vec::new();
        let mut by_stage: Vec<Vec<usize>> = vec![Vec::new(); n];
        for &si in &order {
            let stage = &pipeline.stages[si];
            for combo in cartesian(&stage.matrix) {
                let mut deps = Vec::new();
                for d in &stage.deps {
                    let di = pipeline.stage_index(d).expect("validated");
                    for &ui in &by_stage[di] {
                        let up: &Instance = &instances[ui];
                        let agrees = up.matrix.iter().all(|(a, v)| combo.iter().find(|(b, _)| b == a).is_none_or(|(_, w)| w == v));
                        if agrees {
                            deps.push(ui);
                        }
                    }
                }
                let name = instance_name(&stage.name, &combo);
                by_stage[si].push(instances.len());
                instances.push(Instance { stage: si, name, matrix: combo, deps });
            }
        }
        Graph { pipeline, instances }
    }

    /// Instances of the stage with index `stage`.
    pub fn of_stage(&self, stage: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.instances.len()).filter(move |&i| self.instances[i].stage == stage)
    }

    /// The instances a selector names: `stage`, `stage[axis=value]`, `stage[a=1,b=x]`.
    pub fn select(&self, selector: &str) -> Result<Vec<usize>> {
        let (stage_name, filter) = match selector.split_once('[') {
            Some((s, rest)) => {
                let Some(inner) = rest.strip_suffix(']') else { bail!("`{selector}`: expected STAGE[axis=value,...]") };
                (s, Some(inner))
            }
            None => (selector, None),
        };
        let Some(si) = self.pipeline.stage_index(stage_name) else {
            let names: Vec<&str> = self.pipeline.stages.iter().map(|s| s.name.as_str()).collect();
            bail!("`{selector}`: unknown stage `{stage_name}` (stages: {})", names.join(", "));
        };
        let stage = &self.pipeline.stages[si];
        let mut wanted: Vec<(String, Value)> = Vec::new();
        for part in filter.into_iter().flat_map(|f| f.split(',')).filter(|p| !p.trim().is_empty()) {
            let Some((axis, val)) = part.split_once('=') else { bail!("`{selector}`: `{part}` should be axis=value") };
            let (axis, val) = (axis.trim(), val.trim());
            let Some((_, values)) = stage.matrix.iter().find(|(a, _)| a == axis) else {
                let axes: Vec<&str> = stage.matrix.iter().map(|(a, _)| a.as_str()).collect();
                bail!("`{selector}`: stage `{stage_name}` has no matrix axis `{axis}` (axes: {})", if axes.is_empty() { "none".to_string() } else { axes.join(", ") });
            };
            let Some(v) = values.iter().find(|v| v.to_string() == val) else {
                bail!("`{selector}`: {axis}={val} is not in the matrix ({axis} takes {})", join_values(values));
            };
            wanted.push((axis.to_string(), v.clone()));
        }
        Ok(self
            .of_stage(si)
            .filter(|&i| wanted.iter().all(|(a, v)| self.instances[i].matrix.iter().any(|(b, w)| a == b && v == w)))
            .collect())
    }

    /// `roots` and every instance downstream of them, in graph order.
    pub fn with_dependents(&self, roots: &[usize]) -> Vec<bool> {
        let mut mark = vec![false; self.instances.len()];
        for &r in roots {
            mark[r] = true;
        }
        for i in 0..self.instances.len() {
            if self.instances[i].deps.iter().any(|&d| mark[d]) {
                mark[i] = true;
            }
        }
        mark
    }

    /// `roots` and every instance upstream of them.
    pub fn with_dependencies(&self, roots: &[usize]) -> Vec<bool> {
        let mut mark = vec![false; self.instances.len()];
        for &r in roots {
            mark[r] = true;
        }
        for i in (0..self.instances.len()).rev() {
            if mark[i] {
                for &d in &self.instances[i].deps {
                    mark[d] = true;
                }
            }
        }
        mark
    }
}

fn cartesian(axes: &[(String, Vec<Value>)]) -> Vec<Vec<(String, Value)>> {
    let mut out = vec![Vec::new()];
    for (axis, values) in axes {
        let mut next = Vec::new();
        for prefix in &out {
            for v in values {
                let mut c = prefix.clone();
                c.push((axis.clone(), v.clone()));
                next.push(c);
            }
        }
        out = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn graph() -> Graph {
        let text = "version: 1\nstages:\n  il:\n    bin: il\n    deps: [data]\n    matrix: {model: [flygm, mlp], seed: [1, 2]}\n  data:\n    bin: d\n  ppo:\n    bin: p\n    deps: [il]\n    matrix: {model: [flygm, mlp], seed: [1, 2]}\n  table:\n    bin: t\n    deps: [ppo]\n";
        Graph::new(Pipeline::parse(text, "pipeline.yaml", Path::new("pipeline.yaml"), None, &[]).unwrap())
    }

    #[test]
    fn expands_matrix_and_wires_matching_instances() {
        let g = graph();
        let names: Vec<&str> = g.instances.iter().map(|i| i.name.as_str()).collect();
        assert_eq!(names[0], "data");
        assert_eq!(names[1], "il[model=flygm,seed=1]");
        assert_eq!(names.len(), 1 + 4 + 4 + 1);
        let ppo = g.select("ppo[model=mlp,seed=2]").unwrap();
        assert_eq!(ppo.len(), 1);
        let deps: Vec<&str> = g.instances[ppo[0]].deps.iter().map(|&d| g.instances[d].name.as_str()).collect();
        assert_eq!(deps, ["il[model=mlp,seed=2]"]);
        let table = g.select("table").unwrap()[0];
        assert_eq!(g.instances[table].deps.len(), 4);
    }

    #[test]
    fn selectors_and_their_errors() {
        let g = graph();
        assert_eq!(g.select("il[model=flygm]").unwrap().len(), 2);
        assert_eq!(g.select("il").unwrap().len(), 4);
        let e = g.select("il[sed=1]").unwrap_err().to_string();
        assert_eq!(e, "`il[sed=1]`: stage `il` has no matrix axis `sed` (axes: model, seed)");
        let e = g.select("il[seed=9]").unwrap_err().to_string();
        assert_eq!(e, "`il[seed=9]`: seed=9 is not in the matrix (seed takes 1, 2)");
        assert!(g.select("nope").is_err());
    }

    #[test]
    fn dependents_and_dependencies() {
        let g = graph();
        let il = g.select("il[model=flygm,seed=1]").unwrap();
        let down = g.with_dependents(&il);
        let names: Vec<&str> = (0..g.instances.len()).filter(|&i| down[i]).map(|i| g.instances[i].name.as_str()).collect();
        assert_eq!(names, ["il[model=flygm,seed=1]", "ppo[model=flygm,seed=1]", "table"]);
        let up = g.with_dependencies(&g.select("ppo[model=mlp,seed=1]").unwrap());
        assert_eq!(up.iter().filter(|&&m| m).count(), 3);
    }
}
