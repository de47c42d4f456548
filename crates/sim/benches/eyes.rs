//! The cost of vision (issue 13; prints figures, `cargo bench -p flypipe-sim --bench eyes`):
//! milliseconds per control step of the walking task (the demo's physics: noslip 0, 20 physics
//! steps per 2 ms control step) with the eye images off and on, and rendering both eyes alone,
//! at the paper's 32 x 32 per eye (and 64 x 64 for scale). One thread; Mesa's software renderer
//! where no GPU is present (`LP_NUM_THREADS` sets llvmpipe's own threads; unset here means
//! llvmpipe's default, one per core). `FLYPIPE_BENCH_STEPS` control steps per figure (200).
use flypipe_sim::vision::{Eyes, VisionConfig};
use flypipe_sim::walk::{Command, WalkConfig, WalkEnv};
use flypipe_sim::{Body, FlyConfig, NeuroMechFly, Physics};
use std::time::Instant;

fn main() {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = flypipe_sim::flygym_data_dir(&root).unwrap();
    let n: usize = std::env::var("FLYPIPE_BENCH_STEPS").ok().and_then(|s| s.parse().ok()).unwrap_or(200);
    let fly = NeuroMechFly::build(&dir, &FlyConfig::default(), &Physics::fast()).unwrap();
    let l = fly.layout().clone();
    println!("LP_NUM_THREADS={}", std::env::var("LP_NUM_THREADS").unwrap_or_else(|_| "(unset)".into()));
    // A fixed action: the spawn pose held, adhesion on; the fly stands (no termination in n steps).
    let joints: Vec<f64> = l.init_pose.clone();
    let episode = |vision: VisionConfig| {
        let cfg = WalkConfig { episode_steps: n + 10, vision, ..WalkConfig::default() };
        let mut env = WalkEnv::new(&fly, cfg, fly.spawn(), Command { v: 0.0, psi: 0.0 });
        let action = env.normalise(&joints, &vec![1.0; l.n_adhesion()]);
        let t = Instant::now();
        for _ in 0..n {
            env.step(&action);
            std::hint::black_box(env.observe());
        }
        t.elapsed().as_secs_f64() * 1e3 / n as f64
    };
    let off = episode(VisionConfig::default());
    println!("control step, vision off: {off:.3} ms (physics + observation)");
    for px in [32, 64] {
        let vcfg = VisionConfig { enabled: true, render_px: px, out_px: 16, ..VisionConfig::default() };
        let on = episode(vcfg.clone());
        let mut eyes = Eyes::new(fly.model(), &vcfg).unwrap();
        let mut d = fly.spawn();
        d.forward();
        let mut out = vec![0f32; vcfg.obs_len()];
        let t = Instant::now();
        for _ in 0..n {
            eyes.observe(&mut d, &mut out).unwrap();
        }
        let render = t.elapsed().as_secs_f64() * 1e3 / n as f64;
        // The same with the fly's own geoms (groups 1 and 2) not drawn: the arena alone.
        eyes.hide_groups(&[1, 2]);
        let t = Instant::now();
        for _ in 0..n {
            eyes.observe(&mut d, &mut out).unwrap();
        }
        let arena_only = t.elapsed().as_secs_f64() * 1e3 / n as f64;
        println!("{px} x {px} per eye: both eyes, the arena only (the fly's own geoms not drawn): {arena_only:.3} ms");
        println!(
            "{px} x {px} per eye: control step with vision {on:.3} ms (+{:.0}%); both eyes rendered alone {render:.3} ms = {:.0}% of the step without vision",
            100.0 * (on - off) / off,
            100.0 * render / off
        );
    }
}
