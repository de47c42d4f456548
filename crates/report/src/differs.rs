//! "What differs from the paper", generated from the configuration the run used (the
//! instances' parameters and environment facts, the graph's stats, the calibration) beside the
//! paper's own set-up. The paper's side cites where it says so; a change of configuration
//! changes the report's text, not a hand-written list.

use crate::outline::thousands;
use crate::Study;
use serde_json::Value;

/// One aspect of the set-up.
#[derive(Debug, Clone, PartialEq)]
pub struct Difference {
    /// What (`Connectome`, `Body`, ...).
    pub aspect: String,
    /// The paper's set-up, with where it says so.
    pub paper: String,
    /// This run's.
    pub ours: String,
    /// Whether the two are the same (the row is kept so the list is complete).
    pub same: bool,
}

fn text(v: Option<&Value>) -> String {
    match v {
        None => "not recorded".to_string(),
        Some(Value::String(s)) => s.clone(),
        Some(v) => v.to_string(),
    }
}

fn diff(aspect: &str, paper: &str, ours: String, same: bool) -> Difference {
    Difference { aspect: aspect.into(), paper: paper.into(), ours, same }
}

/// "; N of the M efferent neurons unreachable from the afferent set" where the graph has such
/// neurons (from `stats.json`'s `efferent_hops_from_afferent`): they never see the observation.
fn unreachable_efferent(stats: &serde_json::Value) -> String {
    let Some(h) = stats["efferent_hops_from_afferent"].as_object() else { return String::new() };
    let total: u64 = h.values().filter_map(|v| v.as_u64()).sum();
    match h.get("unreachable").and_then(|v| v.as_u64()) {
        Some(u) if u > 0 => format!("; {u} of its {total} efferent neurons are unreachable from the afferent set (no input path: they never see the observation)"),
        _ => String::new(),
    }
}

/// Every aspect, in the paper's order of presentation.
pub fn differences(study: &Study) -> Vec<Difference> {
    let stats = &study.connectome_stats;
    let env = |k: &str| study.instances.iter().find_map(|p| p.record.env.get(k).cloned()).unwrap_or_else(|| "not recorded".into());
    let il = study.of_stage("il").next();
    let ppo = study.of_stage("ppo").next();
    let il_param = |p: &str| text(il.and_then(|i| i.param(p)));
    let mut out = Vec::new();

    let source = study.data_source();
    let flywire = source.to_lowercase().contains("flywire");
    let neurons = stats["neurons"].as_u64();
    out.push(diff(
        "Connectome",
        "FlyWire FAFB v783: 139,255 neurons (Sec. 3.1)",
        format!(
            "{source}: {} neurons, {} edges{}{}",
            neurons.map_or("?".into(), thousands),
            stats["edges"].as_u64().map_or("?".into(), thousands),
            if flywire { "" } else { " (a synthetic stand-in with FlyWire's columns and class proportions, never FlyWire itself)" },
            unreachable_efferent(stats)
        ),
        flywire && neurons == Some(139_255),
    ));
    out.push(diff(
        "Body and simulator",
        "the flybody fly in MuJoCo (Sec. 4, Vaxenburg et al. 2025)",
        format!("NeuroMechFly v2 from flygym {} in MuJoCo {}", env("flygym"), env("mujoco")),
        false,
    ));
    let expert = study.of_stage("rollouts").next().and_then(|p| p.metrics["data_source"].as_str()).unwrap_or("not recorded").to_string();
    out.push(diff("Expert", "flybody's pre-trained MLP walking policy and its imitation dataset walk_100_in_100_1007 (App. F)", format!("{expert}: the hybrid CPG + turning controller with a tracking loop, its successful episodes over 100 steps"), false));
    let rollouts = study.of_stage("rollouts").next();
    let vision = rollouts.and_then(|p| p.param("walk/vision"));
    let seeing = vision.and_then(|v| v["enabled"].as_bool());
    let ours = match (seeing, vision) {
        (Some(true), Some(v)) => format!(
            "proprioception, mechanosensation and binocular vision: flygym's two eye cameras ({} x {} RGB per eye, fovy 157 degrees) downsampled to {} x {} gray each, in a checkered arena with four pillars",
            text(v.get("render_px")),
            text(v.get("render_px")),
            text(v.get("out_px")),
            text(v.get("out_px"))
        ),
        (Some(false), _) => "proprioception and mechanosensation; vision off (walk.vision.enabled: false)".into(),
        _ => "not recorded".into(),
    };
    out.push(diff("Sensory input", "proprioception, mechanosensation and binocular vision (Sec. 4; 2 x 16 x 16 gray from 32 x 32 RGB per eye, App. B)", ours, false));
    let clock = rollouts.and_then(|p| p.param("walk/clock_obs")).and_then(|v| v.as_str().map(String::from));
    let ours = match clock.as_deref() {
        Some("command") => "walk.clock_obs: command: the observation ends with a CPG clock per leg (sin, cos, magnitude) run by the command's open-loop drive alone; the expert's phases are the clock's and its tracking loop sets only its amplitudes, so nothing the expert computes from the body's state is observed".into(),
        Some(c @ ("feedback" | "feedback_mean" | "feedback_open_loop")) => format!("walk.clock_obs: {c}: the observation ends with the expert's own CPG, whose magnitudes carry its tracking loop's feedback steering: the policies are handed part of their steering (kept only to measure that leak, docs/findings/clock-leak.md)"),
        Some("off") | None if rollouts.is_some() => "no clock (walk.clock_obs: off): the paper's observation; the expert's CPG phases are hidden state".into(),
        _ => "not recorded".into(),
    };
    out.push(diff("Clock in the observation", "none: flybody's expert is an MLP of the observation alone (App. F)", ours, rollouts.is_some() && matches!(clock.as_deref(), None | Some("off"))));
    let cal = &study.calibration;
    let grid = cal["grid"].as_array().map(|g| g.iter().map(|c| format!("({:.2}, {:.2})", c[0].as_f64().unwrap_or(f64::NAN), c[1].as_f64().unwrap_or(f64::NAN))).collect::<Vec<_>>().join(", "));
    out.push(diff(
        "Command grid",
        "(v cm/s, psi rad/s) = (2, 0), (3, 0), (3, 4), (3, 7) (Table 1)",
        match (cal["speed_scale"].as_f64(), cal["yaw_scale"].as_f64(), grid) {
            (Some(v), Some(y), Some(g)) => format!("the paper's commands times the calibrated scales (v x {v:.3}, psi x {y:.3}) = {g}: what this body's expert reaches"),
            _ => "not recorded".into(),
        },
        false,
    ));
    if let Some(i) = il {
        out.push(diff(
            "FlyGM size",
            "32 node channels, 4 message-passing layers, d_enc = 32 (App. A)",
            format!("{} channels, {} rounds, d_enc = {}", il_param("/flygm/channels"), il_param("/flygm/rounds"), il_param("/flygm/enc_dim")),
            i.param("/flygm/channels") == Some(&Value::from(32)) && i.param("/flygm/rounds") == Some(&Value::from(4)) && i.param("/flygm/enc_dim") == Some(&Value::from(32)),
        ));
        let rows = i.param("/flygm/operator/rows").and_then(|v| v.as_str()).unwrap_or("as_stored");
        out.push(diff(
            "Graph operator",
            "M[v] sums v's weighted inputs (Sec. 4, injective sum aggregation)",
            match rows {
                "in_degree" => "each row of W divided by the neuron's in-degree (M[v] their mean), then the global scale; every graph alike".to_string(),
                other => format!("rows {other}: M[v] sums v's weighted inputs, then the global scale"),
            },
            rows == "as_stored",
        ));
        out.push(diff("MLP baseline", "4 x 512 (Sec. 4.1)", format!("{} hidden", il_param("/mlp/hidden")), i.param("/mlp/hidden") == Some(&serde_json::json!([512, 512, 512, 512]))));
        out.push(diff(
            "Imitation",
            "AdamW 1e-4 to convergence on the expert's dataset (App. A, F)",
            format!(
                "AdamW {} for {} epochs of at most {} sequences, {} DAgger rounds",
                il_param("/train/lr"),
                il_param("/train/epochs"),
                il_param("/train/max_sequences_per_epoch"),
                il_param("/dagger/rounds")
            ),
            false,
        ));
    }
    if let Some(p) = ppo {
        let steps = ["num_envs", "rollout_steps", "iterations"].iter().map(|k| p.param(&format!("/train/{k}")).and_then(|v| v.as_u64())).collect::<Option<Vec<u64>>>();
        let horizon = p.metrics["horizon_steps"].as_u64();
        let budget = match (&steps, horizon) {
            (Some(s), Some(h)) => format!(
                "{} environment steps per instance ({} envs x {} steps x {} iterations, about {} episodes of the {h}-step horizon)",
                thousands(s.iter().product()),
                s[0],
                s[1],
                s[2],
                s.iter().product::<u64>() / h.max(1)
            ),
            (Some(s), None) => format!("{} environment steps per instance", thousands(s.iter().product())),
            _ => "? environment steps per instance".into(),
        };
        out.push(diff(
            "PPO",
            "PPO after IL, AdamW 1e-4 (Sec. 3.2, App. A; budget not stated; CleanRL's and flybody's MuJoCo runs take 10^6 steps and more)",
            format!(
                "{budget}, episodes ending by termination or the evaluation's horizon only (carried across checkpoints), actor lr {}",
                text(p.param("/train/actor_lr"))
            ),
            false,
        ));
    }
    if let Some(e) = study.of_stage("eval_expert").next() {
        let held_out = e.param("/bank/episodes").and_then(|v| v.as_str()) == Some("per_state");
        out.push(diff(
            "Evaluation episodes",
            "not stated (Table 1: mean +- std over runs)",
            format!(
                "{} episodes per condition and checkpoint, each from its own walking start{}; a turn and its mirror image pooled in the tables",
                text(e.param("/spec/episodes")),
                if held_out { " taken from an expert episode of its own that no rollouts, IL or PPO episode used (held out)" } else { " (NOT held out: eval_expert.bank.episodes is not per_state)" }
            ),
            false,
        ));
    }
    let mut models: Vec<String> = study.of_stage("eval").filter_map(|p| p.record.matrix.get("model").and_then(|m| m.as_str()).map(String::from)).collect();
    models.sort();
    models.dedup();
    let mut seeds: Vec<u64> = study.of_stage("il").filter_map(|p| p.record.matrix.get("seed").and_then(|m| m.as_u64())).collect();
    seeds.sort_unstable();
    seeds.dedup();
    out.push(diff(
        "Models",
        "FlyGM and its ablations, DP rewiring, Erdos-Renyi, MLP, SNN, five standard GNNs (Table 1, App. F-H)",
        if models.is_empty() {
            "none evaluated".into()
        } else if models.iter().any(|m| ["gcn", "edgecnn", "gat", "sage", "pna"].contains(&m.as_str())) {
            models.join(", ")
        } else {
            format!("{}; no standard GNN in this profile's model list", models.join(", "))
        },
        false,
    ));
    out.push(diff("Seeds", "mean +- std over \"multiple runs\" (count not stated)", format!("seeds {seeds:?}"), false));
    if let Some(f) = study.of_stage("flight_rollouts").next() {
        out.push(diff(
            "Flight body and expert",
            "flybody's fly with its wing-beat pattern generator (recorded kinematics) and a pre-trained expert MLP 256 x 3; observation 104, actions 12 (head 3, wings 6 as residuals, abdomen 2, frequency), 0.6 s episodes, control 2e-4 s (App. \"Flight Task\")",
            format!(
                "NeuroMechFly with MuJoCo fluid forces (flybody's wing joints and fluid ellipsoids on flygym's body, {}), position servos on the wings, our wing-beat generator \
                 (flybody's fallback template, tuned to lift the body) and our feedback flight controller as the expert (no training); observation 66 (no head, abdomen or leg joints), \
                 actions 7 (per wing stroke amplitude, stroke offset, rotation offset; the frequency), {} s episodes, control {} s; commands {}",
                match f.param("/body/leg_tuck").and_then(|v| v.as_array()).map(Vec::len) {
                    Some(0) | None => "legs rigid in flygym's tripod pose, not retracted: our tuck left the MLP unable to imitate the expert at the demo's budget, docs/findings/flight.md".to_string(),
                    Some(n) => format!("legs rigid in a flight tuck ({n} joint angles set)"),
                },
                text(f.param("/task/duration")),
                text(f.param("/task/control_step")),
                text(f.param("/commands")),
            ),
            false,
        ));
    }
    if let Some(f) = study.of_stage("flight_il").next() {
        // Control steps of a flight episode, from the rollouts' task.
        let horizon = study.of_stage("flight_rollouts").next().and_then(|r| Some((r.param("/task/duration")?.as_f64()? / r.param("/task/control_step")?.as_f64()?).round() as u64));
        let horizon = horizon.map(|h| format!("an episode is {} steps", thousands(h))).unwrap_or_else(|| "episode length not recorded".into());
        let ppo = match study.of_stage("flight_ppo").next() {
            Some(p) => format!(
                "then PPO, actor lr {}, {} environment steps per instance ({} x {} x {}; {horizon})",
                text(p.param("/train/actor_lr")),
                ["/train/num_envs", "/train/rollout_steps", "/train/iterations"].iter().map(|k| p.param(k).and_then(|v| v.as_u64()).unwrap_or(0)).product::<u64>(),
                text(p.param("/train/num_envs")),
                text(p.param("/train/rollout_steps")),
                text(p.param("/train/iterations")),
            ),
            None => "no flight PPO in this profile".into(),
        };
        out.push(diff(
            "Flight training",
            "IL then PPO for FlyGM, learning rate 1e-5 (App. \"Flight Task\"); no flight numbers are printed (Fig. 5b)",
            format!("IL at learning rate {}, {} epochs, {ppo}; the models flown on {} held-out starts per command", text(f.param("/train/lr")), text(f.param("/train/epochs")), text(f.param("/eval/episodes_per_command"))),
            false,
        ));
    }
    out.push(diff(
        "Compute",
        "NVIDIA A100 80 GB GPUs, Intel Xeon Gold 6348 (App. A)",
        format!("CPU (instruction set {}) on {}, libtorch {} ({})", env("cpu_isa"), env("platform"), env("libtorch"), env("torch_variant")),
        false,
    ));
    out
}
