//! The flight table (issue 38; paper Sec. 4, Fig. 5b, which gives no flight numbers): the
//! models after flight IL beside the flight expert on the same held-out starts, a column per
//! commanded speed. From every `flight_il` instance's `flight_il.json`.
//!
//! Rows per model: success (% of episodes flying the whole horizon, 0.6 s by default, within
//! the termination distance, 2 cm, of the reference), the heading error over the horizon and the distance from the reference over
//! the horizon, where every step after a termination counts 180 degrees and the termination
//! distance (a short flight never scores better than a full one).

use crate::paper::display_name;
use crate::render::{Better, Group, MetricRow, Table, Value};
use anyhow::{Context, Result};
use serde_json::Value as Json;
use std::collections::BTreeSet;

/// The per-command rows of one flyer (`policy` or `expert`) of a `flight_il.json`.
fn rows<'a>(record: &'a Json, flyer: &str) -> Result<&'a Vec<Json>> {
    record["closed_loop"][flyer].as_array().with_context(|| format!("flight_il.json of {} seed {}: no closed_loop.{flyer}", record["model"], record["seed"]))
}

fn cell(records: &[&Json], flyer: &str, speed: f64, key: &str, scale: f64) -> Result<Option<Value>> {
    let mut xs = Vec::new();
    for r in records {
        if let Some(row) = rows(r, flyer)?.iter().find(|c| c["speed_mm_s"].as_f64() == Some(speed)) {
            xs.push(row[key].as_f64().with_context(|| format!("flight_il.json closed_loop.{flyer}: `{key}` is not a number"))? * scale);
        }
    }
    Ok(Value::over(&xs))
}

/// The flight table from the `flight_il.json` records and the `flight_ppo.json` records
/// (`None` when there are no IL records): per model a group after IL and, where PPO ran, one
/// after IL + PPO.
pub fn flight_table(records: &[Json], ppo: &[Json], profile: &str) -> Result<Option<Table>> {
    let Some(first) = records.first() else { return Ok(None) };
    let speeds: Vec<f64> = rows(first, "expert")?.iter().filter_map(|c| c["speed_mm_s"].as_f64()).collect();
    let mut models: Vec<&str> = Vec::new();
    for r in records {
        if let Some(m) = r["model"].as_str() {
            if !models.contains(&m) {
                models.push(m);
            }
        }
    }
    let metric_rows = |recs: &[&Json], flyer: &str| -> Result<Vec<MetricRow>> {
        let row = |metric: &str, key: &str, scale: f64, better: Better, digits: usize| -> Result<MetricRow> {
            Ok(MetricRow { metric: metric.into(), cells: speeds.iter().map(|&s| cell(recs, flyer, s, key, scale)).collect::<Result<_>>()?, compare: Some(key.into()), better, digits })
        };
        Ok(vec![
            row("Success (%) ↑", "success", 100.0, Better::Higher, 0)?,
            row("Heading err (deg) ↓", "horizon_heading_error_deg", 1.0, Better::Lower, 1)?,
            row("Distance (mm) ↓", "horizon_distance_mm", 1.0, Better::Lower, 2)?,
        ])
    };
    // The expert flew the same starts in every instance: one run, from the first record.
    let mut groups = vec![Group { label: "Expert (our flight controller)".into(), rows: metric_rows(&[first], "expert")? }];
    let mut seeds = BTreeSet::new();
    for m in &models {
        let recs: Vec<&Json> = records.iter().filter(|r| r["model"] == *m).collect();
        seeds.extend(recs.iter().filter_map(|r| r["seed"].as_u64()));
        groups.push(Group { label: format!("{} after IL", display_name(m)), rows: metric_rows(&recs, "policy")? });
        let after: Vec<&Json> = ppo.iter().filter(|r| r["model"] == *m).collect();
        if !after.is_empty() {
            groups.push(Group { label: format!("{} after IL + PPO", display_name(m)), rows: metric_rows(&after, "policy")? });
        }
    }
    let ppo_steps: BTreeSet<u64> = ppo.iter().filter_map(|r| r["env_steps"].as_f64().map(|x| x as u64)).collect();
    let episodes = first["eval"]["episodes_per_command"].as_u64().unwrap_or(0);
    let (duration, limit) = (first["duration_s"].as_f64().unwrap_or(f64::NAN), first["max_distance_mm"].as_f64().unwrap_or(f64::NAN));
    let updates: BTreeSet<u64> = records.iter().filter_map(|r| r["updates"].as_u64()).collect();
    let seed_text = match seeds.len() {
        1 => format!("one run (seed {}), so no ± std", seeds.iter().next().unwrap()),
        _ => format!("mean ± sample std over seeds {}", seeds.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")),
    };
    let caption = format!(
        "Flight (paper Sec. 4, Fig. 5b; the paper gives no flight numbers): after flight IL and after IL + PPO, each model flies {episodes} held-out starts per commanded speed (straight, level), \
         beside our flight controller (the expert) on the same starts. Success: the whole {duration} s within {limit} mm of the reference. Heading err and Distance over the horizon: every step after a \
         termination counts 180 deg and {limit} mm. Models: {seed_text}; IL updates per instance: {}; PPO environment steps per instance: {}. Body: NeuroMechFly with MuJoCo fluid forces, our wing-beat generator and controller, not flybody. \
         Data: {}; profile: {profile}.",
        updates.iter().map(u64::to_string).collect::<Vec<_>>().join(", "),
        if ppo_steps.is_empty() { "none (no flight_ppo)".to_string() } else { ppo_steps.iter().map(u64::to_string).collect::<Vec<_>>().join(", ") },
        first["data_source"].as_str().unwrap_or("unknown"),
    );
    Ok(Some(Table {
        name: "table_flight".into(),
        columns: speeds.iter().map(|s| format!("{s:.0} mm/s")).collect(),
        column_better: vec![],
        groups,
        caption,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn record(model: &str, seed: u64, success: f64) -> Json {
        let row = |s: f64, ok: f64, h: f64| json!({"speed_mm_s": s, "success": ok, "horizon_heading_error_deg": h, "horizon_distance_mm": 2.0});
        json!({"model": model, "seed": seed, "updates": 100, "data_source": "flight test", "duration_s": 0.6, "max_distance_mm": 20.0, "eval": {"episodes_per_command": 4},
               "closed_loop": {"policy": [row(0.0, success, 90.0), row(200.0, success, 120.0)], "expert": [row(0.0, 1.0, 4.0), row(200.0, 1.0, 5.0)]}})
    }

    #[test]
    fn a_row_per_model_beside_the_expert_over_seeds() {
        let mut ppo = record("mlp", 0, 0.75);
        ppo["env_steps"] = json!(3072.0);
        let t = flight_table(&[record("flygm", 0, 0.0), record("flygm", 1, 0.5), record("mlp", 0, 1.0)], &[ppo], "toy").unwrap().unwrap();
        assert_eq!(t.columns, ["0 mm/s", "200 mm/s"]);
        let labels: Vec<&str> = t.groups.iter().map(|g| g.label.as_str()).collect();
        assert_eq!(labels[1..], ["FlyGM after IL", "MLP after IL", "MLP after IL + PPO"]);
        assert!(labels[0].starts_with("Expert"));
        assert_eq!(t.groups[3].rows[0].cells[1].unwrap().mean, 75.0);
        assert!(t.caption.contains("PPO environment steps per instance: 3072"), "{}", t.caption);
        let success = &t.groups[1].rows[0].cells[0].unwrap();
        // Seeds 0 and 1 succeed on 0% and 50%: mean 25, sample std sqrt(2 * 25^2).
        assert_eq!(success.mean, 25.0);
        assert!((success.std.unwrap() - 1250f64.sqrt()).abs() < 1e-9);
        assert!(t.caption.contains("not flybody") && t.caption.contains("seeds 0, 1") && t.caption.contains("the whole 0.6 s within 20 mm"), "{}", t.caption);
        assert!(flight_table(&[], &[], "toy").unwrap().is_none());
    }
}
