# Issue 4: the fly (NeuroMechFly in MuJoCo), the hybrid-CPG expert, its calibration, and the
# filtered expert rollouts. For the lead to merge into pipeline.yaml (stages: and profiles:).
stages:
  # ---------------------------------------------------------------- body and expert (paper Sec. 3.3, App. B)
  calibrate:
    desc: the expert's drive -> (forward speed, yaw rate) map per CPG frequency, its envelope, and the command grid nearest to the paper's (calibration.json)
    bin: calibrate
    deps: []
    env: [flygym]
    params:
      physics:                 # flygym 1.2.1's NeuroMechFly file (Euler, Newton, 1000 iterations, tol 1e-12, multiccd, dt 1e-4 s) ...
        timestep: 0.0001
        integrator: euler
        solver: newton
        iterations: 1000
        tolerance: 1.0e-12
        noslip_iterations: 0   # ... except our choice: no no-slip pass (file: 100), ~3x faster; crates/sim tests/expert.rs fast_physics_keeps_the_gait: speed within 10%, yaw within 0.5 rad/s, tripod kept
        multiccd: true
      cpg_freqs: [12, 18]      # NeuroMechFly v2: 12 Hz; our choice: also 18 Hz, since 12 Hz tops out below the paper's 3 cm/s
      ms: [0.4, 0.8, 1.2]      # our choice: mean descending drive grid (flygym range [-0.5, 1.5])
      deltas: [0.0, 0.4, 0.8]  # our choice: half left/right difference grid (d_L = m - delta, d_R = m + delta), mirrored for right turns
      warmup_s: 0.2            # our choice: walking before measuring (the gait settles in ~0.1 s)
      measure_steps: 150       # our choice: 0.3 s per grid point at 2 ms control steps
      control_dt: 0.002        # flybody walking task: 2 ms control step
      paper_grid: [[2, 0], [3, 0], [3, 4], [3, 7]]  # paper Table 1: (v cm/s, psi rad/s); kept for a body that reaches it
      margin: 0.9              # our choice: scaled grid's largest v and psi at 90% of the envelope; grid = paper grid x (speed_scale, yaw_scale), both in calibration.json and every table
      seed: 0                  # our choice

  rollouts:
    desc: the hybrid-CPG expert rolled out over the training commands from rest and from walking; successful episodes > 100 control steps as a Parquet dataset (steps, episodes, summary)
    bin: rollouts
    deps: [calibrate]
    env: [flygym]
    params:
      physics:                 # must equal calibrate.physics (the drive map is measured under it)
        timestep: 0.0001
        integrator: euler
        solver: newton
        iterations: 1000
        tolerance: 1.0e-12
        noslip_iterations: 0   # see calibrate.physics
        multiccd: true
      walk:
        control_dt: 0.002      # flybody walking task: 2 ms control step (20 physics steps)
        episode_steps: 500     # our choice: 1 s episodes (flybody: 10 s limit; we are CPU-bound)
        n_ref: 16              # our choice: 16 reference frames ...
        ref_stride: 4          # ... every 4 control steps: 128 ms ahead, as flybody's 64 frames x 2 ms
        sigma_pos: 0.785       # flybody walking reward: centre-of-mass sigma 0.0785 cm
        sigma_heading: 0.5     # our choice: heading factor sigma (rad)
        min_height: 0.3        # our choice: thorax below 0.3 mm = fallen (stands at ~1.03 mm)
        max_distance: 3.0      # flybody: terminate beyond 0.3 cm from the reference
      episode:
        settle_s: 0.1          # our choice: stand in the neutral pose before an episode
        warmup_s: 0.2          # our choice: walking before a "walking" start
        action_noise: 0.0      # our choice: applied action = expert mean (1.0 would sample the Gaussian teacher)
      tracking:                # our choice: the published controller is open-loop; a P loop on the reference error feeds the drive map
        k_heading: 4.0         # rad/s of yaw-rate command per rad heading error
        k_lateral: 1.0         # rad/s per mm lateral offset
        k_forward: 0.5         # cm/s per mm longitudinal offset
      action_std: 0.05         # our choice: Gaussian teacher std in normalised action units ([-1, 1])
      episodes_per_command: 4  # our choice
      starts: [rest, walking]  # paper App. B: gait initiation (from rest) and walking
      mirror_turns: true       # our choice: right turns (psi -> -psi) too, so the data set is left/right balanced
      min_length: 100          # paper Sec. 3.3: keep successful episodes exceeding 100 steps
      seed: 0                  # our choice

profiles:
  toy:                         # CI: one short calibration, a handful of episodes
    calibrate.cpg_freqs: [12]
    calibrate.ms: [0.6, 1.2]
    calibrate.deltas: [0.0, 0.6]
    calibrate.measure_steps: 60
    rollouts.walk: {episode_steps: 120}   # just over min_length (maps merge into the defaults)
    rollouts.episodes_per_command: 1
    rollouts.starts: [walking]
    rollouts.mirror_turns: false
  demo: {}                     # the defaults above
  paper:
    calibrate.physics: {noslip_iterations: 100}   # flygym's file settings, exactly
    rollouts.physics: {noslip_iterations: 100}
    rollouts.episodes_per_command: 16  # our choice: more data on a bigger machine
    rollouts.walk: {episode_steps: 1000}  # our choice: 2 s
