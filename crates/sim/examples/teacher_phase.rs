//! Where the command-clock teacher and flygym's teacher part (issue 34,
//! docs/findings/clock-leak.md). On the rollouts' commands (the calibrated grid and its mirrored
//! turns, the tracking loop with the default gains, the demo's physics), from rest and from
//! walking, flygym's controller ([`PhaseSource::Own`], its CPG under the tracking drive) walks,
//! and a command-clock controller ([`PhaseSource::Command`], same initial phases) is stepped on
//! the very same states beside it. Per command and start it prints:
//!
//! - `against`: the fraction of control steps at which a side's tracking drive has the other
//!   sign than the command's open-loop drive (flygym's CPG then runs that side backwards; the
//!   command-clock teacher stops it instead);
//! - `dphase`: the mean |phase difference| of the two teachers' CPGs (rad, over legs and steps);
//! - `label rms`: the RMS difference of their joint labels (normalised action units), over all
//!   steps and over the steps with and without a side against the clock; beside it the RMS of
//!   flygym's joint labels about their own mean, for scale;
//! - `adh`: the fraction of adhesion labels on which the two disagree.
//!
//! `steps` counts the control steps run (episodes end early where flygym's teacher terminates).
//!
//! ```text
//! cargo run --release -p flypipe-sim --example teacher_phase -- CALIBRATE_OUT [episodes=4] [steps=500]
//! ```
use flypipe_sim::calibrate::{Calibration, TrackingGains};
use flypipe_sim::expert::{ExpertConfig, HybridTurningController, PhaseSource};
use flypipe_sim::rng::Rng;
use flypipe_sim::rollout::{spawn_holding_neutral, Drive, EpisodeConfig, StartKind};
use flypipe_sim::steps::PreprogrammedSteps;
use flypipe_sim::walk::{wrap, Command, WalkConfig, WalkEnv};
use flypipe_sim::{Body, FlyConfig, Physics};
use std::path::{Path, PathBuf};

#[derive(Default)]
struct Sums {
    steps: usize,
    against: usize,
    dphase: f64,
    sq: [f64; 2],
    n: [usize; 2],
    own: Vec<(f64, f64)>,
    adh_differ: usize,
}

fn main() -> anyhow::Result<()> {
    let usage = "usage: teacher_phase CALIBRATE_OUT [episodes=4] [steps=500]";
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cal_dir = args.first().filter(|a| !a.contains('=')).ok_or_else(|| anyhow::anyhow!("{usage}"))?;
    let (mut episodes, mut steps_per) = (4u64, 500usize);
    for o in &args[1..] {
        match o.split_once('=') {
            Some(("episodes", v)) => episodes = v.parse()?,
            Some(("steps", v)) => steps_per = v.parse()?,
            _ => anyhow::bail!("{o}: {usage}"),
        }
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = flypipe_sim::flygym_data_dir(&root)?;
    let cal = Calibration::read(Path::new(cal_dir))?;
    let fly = cal.body(&dir, &FlyConfig::default(), &Physics::fast())?;
    let steps = PreprogrammedSteps::load(&dir)?;
    let inverse = cal.map().inverse();
    let gains = TrackingGains::default();
    let drive = Drive::Tracking(&inverse, &gains);
    let ep = EpisodeConfig::default();
    let walk = WalkConfig { episode_steps: steps_per, ..WalkConfig::default() };
    let cfg = |phase| ExpertConfig { cpg_freq: cal.cpg_freq, phase, ..ExpertConfig::default() };
    let cmds = flypipe_sim::world::grid_commands(&cal, true);
    println!("flygym's teacher walking, the command-clock teacher on the same states; {episodes} episodes per command and start, at most {steps_per} steps (calibration {cal_dir})");
    println!("{:>7} {:>6} {:>8} | {:>5} {:>7} {:>6} | {:>9} {:>9} {:>9} {:>9} | {:>6}", "start", "v cm/s", "psi", "steps", "against", "dphase", "label rms", "  against", "  without", "own sd", "adh");
    let nj = fly.layout().n_joints();
    for cmd in &cmds {
        let cmd = Command { v: cmd.v, psi: cmd.psi };
        for start in [StartKind::Rest, StartKind::Walking] {
            let mut s = Sums { own: vec![(0.0, 0.0); nj], ..Sums::default() };
            for seed in 0..episodes {
                let mut own = HybridTurningController::new(cfg(PhaseSource::Own), steps.clone(), &mut Rng::new(seed));
                let mut clock = HybridTurningController::new(cfg(PhaseSource::Command), steps.clone(), &mut Rng::new(seed));
                let mut data = spawn_holding_neutral(&fly, &steps);
                for _ in 0..(ep.settle_s / fly.model().opt().timestep).round() as usize {
                    data.step();
                }
                if start == StartKind::Walking {
                    // run_episode's warm-up: walk under the command, then start the episode (and
                    // its reference) from the state reached.
                    let mut warm = WalkEnv::new(&fly, WalkConfig { episode_steps: usize::MAX, ..walk.clone() }, data, cmd);
                    for _ in 0..(ep.warmup_s / warm.control_dt()).round() as usize {
                        if warm.done.is_some() {
                            break;
                        }
                        let a = drive.step_expert(&mut own, &warm);
                        drive.step_expert(&mut clock, &warm);
                        warm.step(&warm.normalise(&a.joints, &a.adhesion));
                    }
                    data = warm.data;
                }
                let mut env = WalkEnv::new(&fly, walk.clone(), data, cmd);
                let warm_steps = 0;
                let mut t = 0usize;
                while env.done.is_none() {
                    let a = drive.step_expert(&mut own, &env);
                    let b = drive.step_expert(&mut clock, &env);
                    let (la, lb) = (env.normalise(&a.joints, &a.adhesion), env.normalise(&b.joints, &b.adhesion));
                    if t >= warm_steps {
                        let k = a.against_clock.iter().any(|&x| x) as usize;
                        s.steps += 1;
                        s.against += k;
                        s.dphase += (0..6).map(|i| wrap(own.cpg.phases[i] - clock.cpg.phases[i]).abs()).sum::<f64>() / 6.0;
                        s.sq[k] += (0..nj).map(|j| (la[j] - lb[j]).powi(2)).sum::<f64>();
                        s.n[k] += nj;
                        for j in 0..nj {
                            s.own[j].0 += la[j];
                            s.own[j].1 += la[j] * la[j];
                        }
                        s.adh_differ += (nj..la.len()).filter(|&j| la[j] != lb[j]).count();
                    }
                    env.step(&la);
                    t += 1;
                }
            }
            let n = s.steps.max(1) as f64;
            let own_var = s.own.iter().map(|&(a, b)| b / n - (a / n).powi(2)).sum::<f64>() / nj as f64;
            let rms = |sq: f64, n: usize| if n == 0 { f64::NAN } else { (sq / n as f64).sqrt() };
            println!(
                "{:>7} {:>6.2} {:>8.2} | {:>5} {:>7.3} {:>6.3} | {:>9.4} {:>9.4} {:>9.4} {:>9.4} | {:>6.3}",
                start.as_str(), cmd.v / 10.0, cmd.psi, s.steps, s.against as f64 / n, s.dphase / n,
                rms(s.sq[0] + s.sq[1], s.n[0] + s.n[1]), rms(s.sq[1], s.n[1]), rms(s.sq[0], s.n[0]), own_var.max(0.0).sqrt(),
                s.adh_differ as f64 / (n * 6.0),
            );
        }
    }
    Ok(())
}
