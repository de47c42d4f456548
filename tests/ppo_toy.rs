//! The `ppo` stage on the toy profile, run by the runner: PPO keeps the closed-loop return of
//! the IL policies (fine-tuning does not wreck the imitated gait), and an instance killed with SIGKILL mid-run resumes from its scratch
//! snapshot to the same output bytes as the uninterrupted run.

use flypipe_e2e::{repo, Project};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const MODELS: [&str; 10] = [
    "flygm", "flygm_unweighted", "flygm_shared_desc", "flygm_shared_desc_unweighted", "flygm_no_desc",
    "flygm_no_desc_unweighted", "rewired", "erdos_renyi", "mlp", "snn",
];

fn find(dir: &std::path::Path, name: &str) -> bool {
    std::fs::read_dir(dir).map(|rd| rd.flatten().any(|e| e.file_name() == name || (e.path().is_dir() && find(&e.path(), name)))).unwrap_or(false)
}

#[test]
fn toy_ppo_keeps_the_il_return_and_resumes_after_a_kill() {
    let p = Project::new();
    let text = p.ok(&["-p", "toy", "run", "ppo", "-j", "2"]);
    assert!(text.contains(" 0 failed"), "{text}");

    // The deterministic closed-loop return on the training tasks, before (the IL policy) and
    // after PPO, averaged over the toy's models and seeds (768 environment steps each).
    let mut gains = vec![];
    let mut befores = vec![];
    for m in MODELS {
        let name = format!("ppo[model={m},seed=0]");
        let metrics = &p.manifest(&name)["metrics"];
        let (b, a) = (metrics["return_before"].as_f64().unwrap(), metrics["return_after"].as_f64().unwrap());
        assert!(metrics["data_source"].as_str().unwrap().contains("closed loop"), "{name}: {metrics}");
        eprintln!("{name}: return {b:.3} -> {a:.3}");
        gains.push(a - b);
        befores.push(b);
    }
    // 768 steps cannot be expected to improve IL policies that already walk most of the toy's
    // 120-step episodes (returns ~33-44 of at most 120 x 1; PPO learning itself is tested on the
    // memory task in crates/rl tests/ppo.rs). What the toy must show is that fine-tuning keeps
    // the imitated gait: no model loses more than 15% of its return and the mean relative change
    // is small. Measured (2026-12-24, the command clock, episodes carried across segments, the
    // per-minibatch target-KL stop, 2 critic-only iterations): mean -1.2%, worst -2.6% (the
    // MLP, 43.9 -> 42.8); with 1 critic-only iteration the MLP lost 8.9% (13.9% with the
    // target-KL check after each epoch only).
    let rel: Vec<f64> = gains.iter().zip(&befores).map(|(g, b)| g / b).collect();
    let mean = rel.iter().sum::<f64>() / rel.len() as f64;
    assert!(mean > -0.03, "PPO lowered the mean closed-loop return by more than 3%: relative changes {rel:?}");
    for (m, (g, b)) in MODELS.iter().zip(gains.iter().zip(&befores)) {
        assert!(*g > -0.15 * b, "{m}: PPO lost more than 15% of the IL return ({b:.2} -> {:.2})", b + g);
    }

    // SIGKILL the runner once the first segment's snapshot exists; the rerun resumes from it.
    let name = "ppo[model=flygm,seed=0]";
    let want = p.lock()["instances"][name]["output_hash"].clone();
    let mut child = Command::new(repo().join("target/release/flypipe"))
        .current_dir(p.path())
        .args(["-p", "toy", "run", name, "--force", name])
        .env("CI", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let scratch = p.path().join("cache/scratch");
    let t0 = Instant::now();
    while !find(&scratch, "ppo_resume.json") {
        assert!(child.try_wait().unwrap().is_none(), "the run ended before its first snapshot");
        assert!(t0.elapsed() < Duration::from_secs(300), "no snapshot after 300 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let text = p.ok(&["-p", "toy", "run", name, "--force", name]);
    assert!(text.contains("1 ran"), "{text}");
    let m = p.manifest(name);
    assert_eq!(m["metrics"]["resumed_from_segment"], serde_json::json!(1), "{}", m["metrics"]);
    assert_eq!(p.lock()["instances"][name]["output_hash"], want, "the resumed instance differs from the uninterrupted run");
}
