# flypipe: the FlyGM study as a pipeline. This file is its table of contents: every stage, what
# it reads, and every parameter with where it comes from ("paper Sec. X" or "our choice: ...").
#
#   ./flypipe run all                 everything, default profile (demo)
#   ./flypipe -p toy run all          the CI-sized study
#   ./flypipe -S connectome.threshold=10 run connectome    one change, rerun what it affects
#   ./flypipe why connectome          which key field changed since the last run
#
# Format (read by crates/runner/src/pipeline.rs):
#   stages.NAME: bin (a workspace binary under stages/), deps (upstream stages), params (the
#     stage reads exactly these; their canonical values enter its cache key), matrix (one stage,
#     many instances, addressed as NAME[axis=value,...]), env (environment facts beyond the
#     automatic rustc/platform/libtorch/mujoco ones), publish (copy outputs to a folder), enabled,
#     resources (what a Slurm job of the stage asks for; never part of a key), ranges (each
#     number's valid interval, like "(0, inf)" or "[0, 1)"; the runner refuses a value outside it).
#   executor: where stages run (local | slurm), Slurm polling, every stage's default resources.
#   profiles.NAME: `STAGE.PARAM: value`, `STAGE.matrix.AXIS: [...]`, `STAGE.deps: [...]`,
#     `STAGE.enabled: bool`, `STAGE.resources: {...}`, `executor.FIELD: value`. An override must
#     match the default's type.
#
# "${STAGE.KEY}": a parameter that takes another stage's value (resolved after profiles and -S; an
# explicit override of it wins), so values that must agree are written once.
# `→ parameters.md#NAME` after a comment: the measurements behind that value, in
# docs/findings/parameters.md (one section per parameter, with dates and commands).
#
# Stages of the study, in order: connectome (fetch or synthetic -> connectome -> controls),
# expert rollouts, IL, PPO, evaluation over the v/psi grid (eval_expert, eval), tables, figures,
# report.
version: 1
default_profile: demo

# Where the stage processes run (crates/runner/src/executor.rs). `local`: child processes of the
# runner on this machine. `slurm`: each stale instance becomes a Slurm job (the ready instances of
# one stage one job array), into this project's cache/ on a shared filesystem; the job runs the
# same stage binary with the same job file and commits its entry itself. Override per run with
# `flypipe run --executor slurm`, per profile with `executor.kind: slurm`. Nothing here enters a
# cache key: either executor gives the same keys and bytes (tests/slurm.rs, tests/toy_profile.rs).
executor:
  kind: local
  slurm:
    poll_s: 1                  # our choice: first squeue interval; x1.5 while nothing changes...
    poll_max_s: 30             # ... up to this (squeue is one call for all of this run's jobs)
    latency_wait_s: 60         # our choice: how long a finished job's entry may take to appear here (NFS attribute caching)
    max_resubmits: 2           # NODE_FAIL: resubmit with the failed nodes excluded, at most this often
    arrays: true               # one job array per stage's ready instances (they share resources)
    squeue_retries: 10         # consecutive failed squeue calls tolerated (back-off) before giving up waiting; the jobs go on and a rerun adopts them
  resources:                   # every stage's defaults; a stage's `resources:` lays over them
    cpus: 1                    # --cpus-per-task, and the stage's FLYPIPE_THREADS
    mem: 2G                    # --mem (measured demo peaks: calibrate 435 MiB, rollouts 476 MiB, il 868 MiB, ppo 1.2 GiB)
    gpus: 0                    # --gres=gpu:N
    time: "2:00:00"            # --time
    partition: null            # --partition (null: the cluster's default)
    extra: []                  # further sbatch flags as written, e.g. [--account=mylab, --constraint=avx512]

stages:
  # ---------------------------------------------------------------- connectome (paper Sec. 3.1, App. D)
  fetch:
    desc: download the FlyWire FAFB v783 tables (paper profile only), verified by checksum
    bin: fetch
    enabled: false             # the paper profile turns it on; toy and demo run offline
    params:
      mirror: ""               # our choice: "" = the public origins; a folder or http://127.0.0.1:PORT replaces them
      files:                   # name -> pinned sha256; "" = the first download records it in data/pins/flywire-v783.json … → parameters.md#fetch-files
        classification.csv.gz: ""
        neurons.csv.gz: ""
        connections_no_threshold.csv.gz: ""
      retries: 5               # our choice: attempts per file, exponential back-off from 1 s
      timeout_s: 60            # our choice: per-request wait for the response head
      connect_timeout_s: 10    # our choice: a first connection not made in 10 s = offline -> fail at once with instructions
      backoff_ms: 1000         # our choice: first retry back-off, doubling
    ranges:                    # each number's valid interval (see the format note at the top)
      retries:           "[1, inf)"
      timeout_s:         "[1, inf)"
      connect_timeout_s: "[1, inf)"
      backoff_ms:        "[0, inf)"

  synthetic:
    desc: a synthetic stand-in connectome in the FlyWire file formats (toy and demo profiles); always labelled synthetic
    bin: synthetic
    params:
      neurons: 139255          # v783 proofread neurons (shared/notes/flywire.md); profiles shrink it
      mean_degree: 108.4       # v783: 15,091,983 connected pairs / 139,255 neurons, no threshold
      seed: 0                  # our choice: the stand-in is a pure function of this seed
      formats: [csv, feather]  # our choice: both FlyWire forms (Codex CSV.gz, Zenodo Feather)
      feather_compression: lz4 # our choice: what pyarrow writes by default for Feather v2
    ranges:                    # each number's valid interval (see the format note at the top)
      neurons:     "[1, inf)"
      mean_degree: "[0, inf)"
      seed:        "[0, inf)"

  connectome:
    desc: the signed synapse graph W (CSR and its transpose), node table, stats, super_class matrix (Fig. 2a data)
    bin: connectome
    deps: [synthetic]          # the paper profile reads [fetch] instead
    params:
      threshold: 5             # our choice (paper does not state it): FlyWire/Codex and Pospisil 2024 convention … → parameters.md#connectome-threshold
      excitatory: [ACh, Glu, Asp, His]  # paper Sec. 3.1: S_exc
      inhibitory: [GABA, Gly]           # paper Sec. 3.1: S_inh; DA, 5-HT, OA (and unknown) are in neither set -> weight 0
      scaling: spectral_radius # our choice (paper silent): the effectome view the paper follows (Sec. 3.1, Pospisil 2024); also none | input_total
      spectral_radius: 0.99    # Pospisil et al. 2024: W scaled to spectral radius 0.99
      power_iterations: 200    # our choice: power-iteration steps per spectral-radius estimate
      unlabelled_flow: intrinsic # our choice: neurons with no flow label are neither inputs nor outputs; also drop | error
      isolated: keep           # our choice: keep neurons without edges so V = the proofread v783 set; also drop
      zero_weight_edges: keep  # our choice: edges from modulatory/unknown neurons stay in the topology with W = 0; also drop
      edges: auto              # our choice: feather, else connections_no_threshold.csv.gz, else connections.csv.gz (>= 5 only)
    ranges:                    # each number's valid interval (see the format note at the top)
      threshold:        "[0, inf)"
      spectral_radius:  "(0, inf)"
      power_iterations: "[1, inf)"

  controls:
    desc: topology controls with the same node table, unit-weighted (paper Sec. 4.1) - degree-preserving rewiring and Erdos-Renyi
    bin: controls
    deps: [connectome]
    params:
      seed: 0                  # our choice
      swaps_per_edge: 10       # our choice (paper: "randomly shuffled edges preserving in/out-degree", count not stated): 10 x |E| double-edge swaps
    ranges:                    # each number's valid interval (see the format note at the top)
      seed:           "[0, inf)"
      swaps_per_edge: "[0, inf)"

  # ---------------------------------------------------------------- body and expert (paper Sec. 4 opening, App. B)
  layout:
    desc: ForceAtlas2 positions of every neuron over its weighted connections (Fig. 2b, Fig. 6a; the figures draw those over 25 synapses), layout.parquet
      (index, x, y, degree) and layout.json
    bin: layout
    resources: {cpus: 2}         # Barnes-Hut repulsion in parallel
    deps: [connectome]
    params:
      min_synapses: 0          # deviation (paper App., Fig. 2b: syn_total > 25): laid out over every connection … → parameters.md#layout-min-synapses
      forceatlas2:             # Jacomy et al. 2014 with a Barnes-Hut quadtree (crates/layout); the same bytes on any thread count
        iterations: 400        # our choice: measured 98 s at the full v783 size … → parameters.md#layout-forceatlas2-iterations
        theta: 1.2             # Gephi default
        scaling_ratio: 2.0     # Gephi default (>= 100 nodes)
        gravity: 1.0           # Gephi default
        strong_gravity: false  # Gephi default
        edge_weight_influence: 1.0  # Gephi default: attraction proportional to syn_total
        jitter_tolerance: 1.0  # Gephi default
        lin_log: false         # Gephi default
        seed: 0                # our choice: initial positions
    ranges:                    # each number's valid interval (see the format note at the top)
      min_synapses:                      "[0, inf)"
      forceatlas2.iterations:            "[1, inf)"
      forceatlas2.theta:                 "[0, inf)"
      forceatlas2.scaling_ratio:         "(0, inf)"
      forceatlas2.gravity:               "[0, inf)"
      forceatlas2.edge_weight_influence: "[0, inf)"
      forceatlas2.jitter_tolerance:      "(0, inf)"
      forceatlas2.seed:                  "[0, inf)"

  calibrate:
    desc: the expert's drive -> (forward speed, yaw rate) map per CPG frequency, its envelope, and the command grid nearest to the paper's (calibration.json)
    bin: calibrate
    resources: {cpus: 2}         # parallel physics probes
    deps: []
    env: [flygym]
    params:
      physics:                 # flygym 1.2.1's NeuroMechFly file (Euler, Newton, 1000 iterations, tol 1e-12, multiccd, dt 1e-4 s) ...
        timestep: 0.0001
        integrator: euler
        solver: newton
        iterations: 1000
        tolerance: 1.0e-12
        noslip_iterations: 0   # ... except our choice: no no-slip pass (file: 100), ~3x faster … → parameters.md#calibrate-physics-noslip-iterations
        multiccd: true
      cpg_freqs: [12, 18]      # NeuroMechFly v2: 12 Hz; our choice: also 18 Hz, since 12 Hz tops out below the paper's 3 cm/s
      ms: [0.4, 0.8, 1.2]      # our choice: mean descending drive grid (flygym range [-0.5, 1.5])
      deltas: [0.0, 0.4, 0.8]  # our choice: half left/right difference grid (d_L = m - delta, d_R = m + delta). From 0 … → parameters.md#calibrate-deltas
      warmup_s: 0.2            # our choice: walking before measuring (the gait settles in ~0.1 s)
      measure_steps: 150       # our choice: 0.3 s per walk at 2 ms control steps ...
      repeats: 1               # our choice: walks per grid point, each its own seed, averaged (spread in calibration.json) → parameters.md#calibrate-repeats
      control_dt: 0.002        # flybody walking task: 2 ms control step
      paper_grid: [[2, 0], [3, 0], [3, 4], [3, 7]]  # paper Table 1: (v cm/s, psi rad/s); kept for a body that reaches it
      margin: 0.9              # our choice: scaled grid's largest v and psi at 90% of the envelope; grid = paper grid x … → parameters.md#calibrate-margin
      seed: 0                  # our choice
      action_range:            # our choice: each joint's own range for the action (crates/sim action.rs) → parameters.md#calibrate-action-range
        rule: gait             # ... (also: flygym, [-pi, pi] for every joint)
        magnitude: 1.5         # ... at the largest CPG magnitude (flygym's drive range tops at 1.5) ...
        margin: 0.25           # ... widened by 25% of its span on each side (room for the rule corrections and exploration) ...
        min_half_width: 0.1    # ... and to at least +-0.1 rad (joints the step barely moves)
    ranges:                    # each number's valid interval (see the format note at the top)
      physics.timestep:            "(0, inf)"
      physics.iterations:          "[1, inf)"
      physics.tolerance:           "[0, inf)"
      physics.noslip_iterations:   "[0, inf)"
      cpg_freqs:                   "(0, inf)"
      ms:                          "[-0.5, 1.5]"
      deltas:                      "[0, inf)"
      warmup_s:                    "[0, inf)"
      measure_steps:               "[1, inf)"
      repeats:                     "[1, inf)"
      control_dt:                  "(0, inf)"
      paper_grid:                  "(-inf, inf)"
      margin:                      "(0, 1]"
      seed:                        "[0, inf)"
      action_range.magnitude:      "(0, inf)"
      action_range.margin:         "[0, inf)"
      action_range.min_half_width: "[0, inf)"

  rollouts:
    desc: the hybrid-CPG expert rolled out over the training commands from rest and from walking; successful episodes > 100 control steps as a Parquet dataset
      (steps, episodes, summary)
    bin: rollouts
    deps: [calibrate]
    env: [flygym]
    params:
      physics: "${calibrate.physics}"   # the drive map is measured under it, so the same settings, written once
      walk:
        control_dt: 0.002      # flybody walking task: 2 ms control step (20 physics steps)
        episode_steps: 500     # our choice: 1 s episodes (flybody: 10 s limit; we are CPU-bound)
        n_ref: 16              # our choice: 16 reference frames ...
        ref_stride: 4          # ... every 4 control steps: 128 ms ahead, as flybody's 64 frames x 2 ms
        sigma_pos: 0.785       # flybody walking reward: centre-of-mass sigma 0.0785 cm
        sigma_heading: 0.5     # our choice: heading factor sigma (rad)
        min_height: 0.3        # our choice: thorax below 0.3 mm = fallen (stands at ~1.03 mm)
        max_distance: 3.0      # flybody: terminate beyond 0.3 cm from the reference
        clock_obs: command  # deviation: a clock fed by the command only (sim walk.rs ClockObs); off: paper; feedback … → parameters.md#rollouts-walk-clock-obs
        vision:                # the eye images (paper Sec. 4, App. B; crates/sim vision.rs) … → parameters.md#rollouts-walk-vision
          enabled: false       # off here, in the demo and the toy; on in the paper profile. Measured … → parameters.md#rollouts-walk-vision-enabled
          render_px: 32        # paper App. B: 32 x 32 x 3 RGB per eye ...
          out_px: 16           # ... downsampled to 16 x 16 gray per eye (BT.601 luma, 2 x 2 block means): 512 values
          arena:               # our choice: what the eyes (and the snapshots) see; visual only, no contact … → parameters.md#rollouts-walk-vision-arena
            checker_mm: 2.0    # floor squares (mm; about a body length); 0 = plain grey floor
            pillars:           # cylinders around the start (mm), one per quadrant → parameters.md#rollouts-walk-vision-arena-pillars
              - {x: 17.5, y: 17.5, radius: 3.0, height: 12.0, rgb: [0.84, 0.15, 0.16]}
              - {x: -17.5, y: 17.5, radius: 3.0, height: 8.0, rgb: [0.12, 0.47, 0.71]}
              - {x: -17.5, y: -17.5, radius: 3.0, height: 16.0, rgb: [0.17, 0.63, 0.17]}
              - {x: 17.5, y: -17.5, radius: 3.0, height: 10.0, rgb: [0.95, 0.77, 0.06]}
      episode:
        settle_s: 0.1          # our choice: stand in the neutral pose before an episode
        warmup_s: 0.2          # our choice: walking before a "walking" start
        action_noise: 0.0      # our choice: applied action = expert mean (1.0 would sample the Gaussian teacher)
      tracking:                # our choice: the published controller is open-loop; a P loop on the reference error feeds the drive map
        k_heading: 4.0         # rad/s of yaw-rate command per rad heading error
        k_lateral: 1.0         # rad/s per mm lateral offset
        k_forward: 0.5         # cm/s per mm longitudinal offset
      action_std: 0.05         # our choice: Gaussian teacher std in normalised action units ([-1, 1])
      episodes_per_command: 4  # our choice: expert episodes per (command, start); 8 did no better → parameters.md#rollouts-episodes-per-command
      starts: [rest, walking]  # paper App. B: gait initiation (from rest) and walking
      mirror_turns: true       # our choice: right turns (psi -> -psi) too, so the data set is left/right balanced
      min_length: 100          # paper Sec. 4 (opening): keep only successful episodes exceeding 100 steps
      seed: 0                  # our choice
      heldout_seeds: 1         # our choice: the last repetition of every (command, start) is held out … → parameters.md#rollouts-heldout-seeds
      heldout_commands: true   # our choice: also one episode per start of each command halfway between two grid … → parameters.md#rollouts-heldout-commands
      ambiguity_queries: 400   # our choice: steps whose 5 nearest observations … → parameters.md#rollouts-ambiguity-queries
    ranges:                    # each number's valid interval (see the format note at the top)
      walk.control_dt:                  "(0, inf)"
      walk.episode_steps:               "[1, inf)"
      walk.n_ref:                       "[1, inf)"
      walk.ref_stride:                  "[1, inf)"
      walk.sigma_pos:                   "(0, inf)"
      walk.sigma_heading:               "(0, inf)"
      walk.min_height:                  "[0, inf)"
      walk.max_distance:                "(0, inf)"
      walk.vision.render_px:            "[1, inf)"
      walk.vision.out_px:               "[1, inf)"
      walk.vision.arena.checker_mm:     "[0, inf)"
      walk.vision.arena.pillars.x:      "(-inf, inf)"
      walk.vision.arena.pillars.y:      "(-inf, inf)"
      walk.vision.arena.pillars.radius: "(0, inf)"
      walk.vision.arena.pillars.height: "(0, inf)"
      walk.vision.arena.pillars.rgb:    "[0, 1]"
      episode.settle_s:                 "[0, inf)"
      episode.warmup_s:                 "[0, inf)"
      episode.action_noise:             "[0, inf)"
      tracking:                         "[0, inf)"
      action_std:                       "(0, inf)"
      episodes_per_command:             "[1, inf)"
      min_length:                       "[0, inf)"
      seed:                             "[0, inf)"
      heldout_seeds:                    "[0, inf)"
      ambiguity_queries:                "[0, inf)"

  # ---------------------------------------------------------------- imitation learning (paper Sec. 3.2, App. A, E, F)
  il:
    desc: imitation learning of one model variant and seed from the expert rollouts (KL + annealed MSE, AdamW, ReduceLROnPlateau); training curves = Fig. 3 data
    bin: il
    resources: {cpus: 2, mem: 3G, time: "4:00:00"}   # libtorch keeps torch_threads (1); the closed-loop episodes use the job's CPUs
    deps: [connectome, controls, rollouts, calibrate]   # calibrate: the teacher's drive map and action interface, for the closed loop
    env: [flygym, cpu_isa]   # cpu_isa: which clone of the CSR kernels runs (avx512f / fma / default; they differ in the last bits)
    matrix:
      model:                   # flypipe_nn::policy::VARIANTS
        - flygm                          # paper Sec. 3.1: connectome, signed weights, per-neuron descriptors
        - flygm_unweighted               # App. G: unit edge weights
        - flygm_shared_desc              # App. G: descriptors shared per super_class
        - flygm_shared_desc_unweighted   # App. G
        - flygm_no_desc                  # App. G: no descriptors
        - flygm_no_desc_unweighted       # App. G
        - rewired                        # Sec. 4.1: degree-preserving rewiring, unit weights, per-neuron descriptors
        - erdos_renyi                    # Sec. 4.1: matched node and edge counts, unit weights, per-neuron descriptors
        - mlp                            # Sec. 4.1: 4 x 512
        - snn                            # App. F
        - gcn                            # App. H: the standard GNNs on the connectome's edges (il.params.gnn)
        - edgecnn                        # App. H
        - gat                            # App. H
        - sage                           # App. H
        - pna                            # App. H
      seed: [0, 1, 2]          # our choice: the paper reports mean +- std over "multiple runs" (count not stated)
    params:
      torch_threads: 1         # our choice: libtorch intra-op threads per instance; a parameter because results depend on it … → parameters.md#il-torch-threads
      device: cpu              # where the model computes: cpu | cuda | cuda:N (flypipe_nn::device). In the cache key … → parameters.md#il-device
      policy:                  # shared by every model
        norm_clip: 10.0        # our choice (paper: RunningNorm, App. A; clip not stated): CleanRL's observation clip
        norm_eps: 1.0e-8       # our choice: variance floor of RunningNorm. Measured on the demo dataset … → parameters.md#il-policy-norm-eps
        min_std: 1.0e-3        # our choice: added after the softplus std head so log sigma stays finite
      flygm:                   # FlyGM architecture (paper Sec. 3.1, Alg. 1, App. A); the variant sets topology, weights, descriptors
        channels: 32           # paper App. A: 32 node channels
        rounds: 4              # paper App. A: 4 message-passing layers = K rounds of M = W H per control step, W applied once per round
        enc_dim: 32            # paper Sec. 3.1: d_enc = 32
        descriptor_dim: 16     # our choice (paper: eta_v in R^D, D not stated)
        psi_hidden: [32]       # our choice (paper: "a shared MLP f_psi", widths not stated): [C+D] -> 32 -> ReLU -> C
        psi_output: tanh       # our choice: bounded states like the afferent gate's tanh; also identity
        psi_weights: tied      # our choice (Alg. 1 loops one f_psi): shared by the K rounds; also untied → parameters.md#il-flygm-psi-weights
        update: replace        # paper Alg. 1: H[v] <- f_psi([M[v] || eta_v]); also gated … → parameters.md#il-flygm-update
        inject: once           # paper Alg. 1: the afferent gate once per control step before the K rounds … → parameters.md#il-flygm-inject
        dec_hidden: [256]      # our choice (paper: "a multi-layer perceptron with ReLU", widths not stated)
        init: he               # our choice: He-uniform, zero bias; also torch (PyTorch's default: learns several times slower) → parameters.md#il-flygm-init
        operator:              # our choice (paper silent): one scaling rule for every FlyGM graph → parameters.md#il-flygm-operator
          rule: spectral_radius
          target: "${connectome.spectral_radius}"     # a reference: the connectome stage's value, written once
          iterations: "${connectome.power_iterations}"
          rows: as_stored      # paper Sec. 4 ("injective sum aggregation", Xu 2019): M[v] sums v's weighted inputs … → parameters.md#il-flygm-operator-rows
      mlp:
        hidden: [512, 512, 512, 512]  # paper Sec. 4.1; layer pattern of the flybody expert (App. A): Linear -> LayerNorm -> tanh, then Linear -> ELU
      snn:                     # paper App. F (SpikingJelly LIFNode, surrogate.ATan)
        widths: [32, 512, 512, 512, 512]  # paper App. F: Linear(obs->32) -> LIF -> Linear(32->512) -> LIF -> [Linear(512->512) -> LIF] x 3
        tau: 2.0               # paper App. F
        v_threshold: 1.0       # SpikingJelly default
        v_reset: 0.0           # SpikingJelly default (hard reset)
        surrogate_alpha: 2.0   # SpikingJelly ATan default
      gnn:                     # the standard GNNs of paper App. H (flypipe_nn::gnn, checked against PyG 2.8.0): FlyGM's encoder … → parameters.md#il-gnn
        gcn: {dim: 16, depth: 4}       # paper App. H, Table: the largest that fit one A100 80 GB
        edgecnn: {dim: 4, depth: 2}    # paper App. H
        gat: {dim: 8, depth: 2}        # paper App. H (one head)
        sage: {dim: 16, depth: 4}      # paper App. H (mean aggregation, root weight)
        pna: {dim: 4, depth: 2}        # paper App. H (mean/min/max/std x identity/amplification/attenuation)
        memory_budget_gib: 16          # our choice: what one update may keep for backward … → parameters.md#il-gnn-memory-budget-gib
      train:                   # the IL loop (flypipe_nn::il)
        epochs: 100            # our choice (paper: "trained to convergence"); the best-validation epoch is kept
        batch_size: 16         # our choice: sequences per update (= environments batched along FlyGM's channels)
        seq_len: 8             # our choice (paper: not stated): truncated-BPTT length … → parameters.md#il-train-seq-len
        burn_in: 0             # our choice: no state warm-up before a sequence. > 0: each window is first run … → parameters.md#il-train-burn-in
        order: shuffled        # our choice (paper silent): windows shuffled across episodes, each from a cleared state … → parameters.md#il-train-order
        lr: 1.0e-4             # paper App. A/E: AdamW, 1e-4 (walking)
        weight_decay: 0.01     # our choice: PyTorch's AdamW default
        decay_on: weights      # our choice (paper silent): decay weight matrices only; biases … → parameters.md#il-train-decay-on
        grad_clip: 1.0         # our choice (paper App. A: "gradient clipping", norm not stated)
        alpha: 1.0             # our choice (paper Sec. 3.2: "a constant balancing the scale of mu and log sigma", value not stated)
        lambda0: 10.0          # paper App. F: lambda = max(0, 10 (1 - step/100))
        lambda_steps: 100.0    # paper App. F (step = optimizer update)
        plateau_factor: 0.5    # paper App. F: ReduceLROnPlateau factor 0.5
        plateau_patience: 5    # paper App. F: patience 5 (epochs), on validation loss
        plateau_threshold: 1.0e-4  # PyTorch default (relative)
        min_lr: 0.0            # PyTorch default
        val_fraction: 0.2      # our choice: episodes held out for validation (split by episode)
        split_seed: 0          # our choice: one split for every model and seed
        max_sequences_per_epoch: 0  # our choice: 0 = every training sequence each epoch
        max_val_sequences: 0   # our choice: 0 = every validation sequence; else a fixed subset drawn with split_seed
        select_by: kl          # our choice: the kept (best) epoch is the one with the lowest validation KL … → parameters.md#il-train-select-by
        kl_direction: policy_expert  # paper Sec. 3.2: KL(N(mu_t, sigma_t) || N(mu_s, sigma_s)) with … → parameters.md#il-train-kl-direction
        balance: blocks  # our choice (the paper: one Gaussian, every dimension summed): each block of the action layout … → parameters.md#il-train-balance
        split: dataset         # our choice: validate on the dataset's held-out episodes … → parameters.md#il-train-split
        closed_loop_every: 0   # our choice: closed-loop check every N epochs (0: none); select_by … → parameters.md#il-train-closed-loop-every
        ema: 0.998             # our choice (paper silent): Polyak averaging of the weights, decay per update … → parameters.md#il-train-ema
        batch_parts: 1         # our choice: 1 or 2 parts per batch on 2 threads, 1.87x alone (docs/findings/training-speed.md); -j 2 fills the cores

      dagger:                  # flypipe_rl::dagger (Ross et al. 2011): roll the policy out … → parameters.md#il-dagger
        rounds: 0              # our choice: off by default; the walking schedule uses 5 (Ross et al. 2011) → parameters.md#il-dagger-rounds
        episodes_per_task: 1   # roll-outs per (command, start) per round
        beta: 0.5              # probability per step that the expert acts in round 1 (DAgger's mixing) ...
        beta_decay: 0.5        # ... times this per round
        epochs_per_round: 2    # training epochs after each aggregation
        min_steps: 8           # shortest labelled episode kept (at least one training window)
        seed: 3000             # episode seeds and mixing draws, apart from the report's and the check's
        keep: round            # our choice: each round keeps the best epoch … → parameters.md#il-dagger-keep
        focus: 12              # our choice: extra roll-outs per round from round 2 on, given to the tasks … → parameters.md#il-dagger-focus
      closed_loop:             # the policy in the loop (the walking world of env.json; the expert as the teacher)
        enabled: true
        num_envs: 8            # environments stepped together
        bank: {per_command: 8, spacing: 10, seed: 0}   # = ppo.bank
        check: {episodes_per_task: 1, seed: 2000}      # the check every train.closed_loop_every epochs
        report: {episodes_per_task: 16, seed: 1000}  # the final report: the policy and the expert on the same episodes … → parameters.md#il-closed-loop-report
    ranges:                    # each number's valid interval (see the format note at the top)
      seed:                                 "[0, inf)"
      torch_threads:                        "[1, inf)"
      policy.norm_clip:                     "(0, inf)"
      policy.norm_eps:                      "(0, inf)"
      policy.min_std:                       "(0, inf)"
      flygm.channels:                       "[1, inf)"
      flygm.rounds:                         "[1, inf)"
      flygm.enc_dim:                        "[1, inf)"
      flygm.descriptor_dim:                 "[0, inf)"
      flygm.psi_hidden:                     "[1, inf)"
      flygm.dec_hidden:                     "[1, inf)"
      mlp.hidden:                           "[1, inf)"
      snn.widths:                           "[1, inf)"
      snn.tau:                              "(0, inf)"
      snn.v_threshold:                      "(0, inf)"
      snn.v_reset:                          "(-inf, inf)"
      snn.surrogate_alpha:                  "(0, inf)"
      gnn:                                  "[1, inf)"
      train.epochs:                         "[1, inf)"
      train.batch_size:                     "[1, inf)"
      train.seq_len:                        "[1, inf)"
      train.burn_in:                        "[0, inf)"
      train.lr:                             "(0, inf)"
      train.weight_decay:                   "[0, inf)"
      train.grad_clip:                      "(0, inf)"
      train.alpha:                          "[0, inf)"
      train.lambda0:                        "[0, inf)"
      train.lambda_steps:                   "(0, inf)"
      train.plateau_factor:                 "(0, 1)"
      train.plateau_patience:               "[0, inf)"
      train.plateau_threshold:              "[0, inf)"
      train.min_lr:                         "[0, inf)"
      train.val_fraction:                   "[0, 1)"
      train.split_seed:                     "[0, inf)"
      train.max_sequences_per_epoch:        "[0, inf)"
      train.max_val_sequences:              "[0, inf)"
      train.closed_loop_every:              "[0, inf)"
      train.ema:                            "[0, 1)"
      train.batch_parts:                    "[1, 2]"
      dagger.rounds:                        "[0, inf)"
      dagger.episodes_per_task:             "[1, inf)"
      dagger.beta:                          "[0, 1]"
      dagger.beta_decay:                    "[0, 1]"
      dagger.epochs_per_round:              "[1, inf)"
      dagger.min_steps:                     "[1, inf)"
      dagger.seed:                          "[0, inf)"
      dagger.focus:                         "[0, inf)"
      closed_loop.num_envs:                 "[1, inf)"
      closed_loop.bank.per_command:         "[1, inf)"
      closed_loop.bank.spacing:             "[1, inf)"
      closed_loop.bank.seed:                "[0, inf)"
      closed_loop.check.episodes_per_task:  "[1, inf)"
      closed_loop.check.seed:               "[0, inf)"
      closed_loop.report.episodes_per_task: "[1, inf)"
      closed_loop.report.seed:              "[0, inf)"

  # ---------------------------------------------------------------- PPO after imitation (paper Sec. 3.2, App. A)
  ppo:
    desc: PPO fine-tuning of each IL instance in closed loop (the policy drives the body; MLP critic); per-update and per-episode logs, checkpoints,
      closed-loop returns before and after
    bin: ppo
    resources: {cpus: 2, mem: 3G, time: "4:00:00"}
    deps: [il, connectome, controls, calibrate, rollouts]   # one instance per il instance (same matrix values); rollouts for env.json
    env: [flygym, cpu_isa]
    matrix:
      # = il.matrix.model
      model: [flygm, flygm_unweighted, flygm_shared_desc, flygm_shared_desc_unweighted, flygm_no_desc, flygm_no_desc_unweighted, rewired, erdos_renyi, mlp,
              snn, gcn, edgecnn, gat, sage, pna]
      seed: [0, 1, 2]          # = il.matrix.seed
    params:
      torch_threads: 1         # our choice: as il.torch_threads (results depend on it); the environments use the runner's threads
      device: cpu              # = il.device: the policy, the IL reference and the value network … → parameters.md#ppo-device
      # The task set-up (physics, walk, episode starts, the teacher's tracking loop and std,
      # mirrored turns) is the rollouts' own: read from their env.json, so the policy meets the
      # observation and body it imitated; tasks = calibrated grid (x mirrored turns) x starts,
      # drawn uniformly at every reset.
      bank:                    # our choice: walking starts from a bank of expert states (no 0.2 s warm-up per reset)
        per_command: 8         # states per command, ...
        spacing: 10            # ... 10 control steps (20 ms, ~1/4 gait cycle at 12 Hz) apart
        seed: 0
      value:                   # paper Sec. 3.2: "a simple MLP as the value network"; flybody's critic: 512-512-256 with LayerNorm
        hidden: [512, 512, 256]
        layer_norm: true
      eval:                    # closed-loop check before and after PPO (the IL start vs the result): deterministic mean action
        episodes_per_task: 1   # our choice: one episode per (command, start)
        seed: 1000             # our choice: start-bank picks and rest phases, disjoint from training seeds
      train:                   # flypipe_rl::ppo::PpoParams
        num_envs: 8            # our choice (CleanRL 1, flybody's PPO 32 actors): what 2 cores step at ~90% of 2x
        rollout_steps: 64      # our choice: 8 x 64 = 512 steps per update (CleanRL 2048)
        seq_len: 16            # our choice: recurrent re-run chunk (32 ms); the state is stored at chunk starts
        iterations: 24         # 24 x 512 = 12,288 environment steps per instance … → parameters.md#ppo-train-iterations
        segment_iterations: 8  # our choice: checkpoint + resume snapshot every 8 iterations (512 steps per env) … → parameters.md#ppo-train-segment-iterations
        epochs: 4              # flybody PPO / CleanRL LSTM: 4 (CleanRL continuous: 10)
        minibatches: 4         # CleanRL LSTM / flybody PPO: 4
        gamma: 0.99            # CleanRL, flybody
        gae_lambda: 0.95       # CleanRL, flybody
        clip: 0.2              # CleanRL, flybody
        value_clip: 0.0        # our choice: off (CleanRL: on at 0.2; only sensible with normalised rewards, rl.md)
        vf_coef: 0.5           # CleanRL, flybody
        ent_coef: 0.0          # CleanRL continuous (flybody PPO: 0.01)
        norm_adv: true         # CleanRL
        max_grad_norm: 0.5     # CleanRL, flybody
        actor_lr: 1.0e-4       # paper App. A: AdamW 1e-4 (walking)
        critic_lr: 1.0e-3      # DPPO's Gaussian fine-tuning: critic 1e-3
        weight_decay: 0.0      # our choice: no decay in fine-tuning (AdamW as plain Adam + decoupled 0)
        decay_on: weights      # = il.train.decay_on (matters only with weight_decay > 0)
        lr_schedule: linear    # CleanRL: linear anneal to 0; also constant, plateau … → parameters.md#ppo-train-lr-schedule
        plateau_factor: 0.5    # paper App. F's ReduceLROnPlateau factor (used with lr_schedule: plateau)
        plateau_patience: 5    # as IL (iterations here)
        plateau_threshold: 1.0e-4  # PyTorch default
        min_lr: 0.0            # PyTorch default
        target_kl: 0.05        # our choice (CleanRL: off): SB3's rule … → parameters.md#ppo-train-target-kl
        critic_warmup: 2       # DPPO: 2 critic-only iterations (PIRLNav: 50 updates); the actor is frozen meanwhile
        kl_to_il: 0.0          # our choice: off, the paper has no KL term; > 0 adds c KL(pi || pi_IL) (kickstarting)
        norm_reward: true      # CleanRL: NormalizeReward(gamma)
        reward_clip: 10.0      # CleanRL
        update_obs_norm: true  # paper App. A: RunningNorm "operates online and is updated during training" … → parameters.md#ppo-train-update-obs-norm
        batch_parts: 1         # our choice: 1 or 2 parts per minibatch's policy re-run on 2 threads (as il.train.batch_parts; docs/findings/training-speed.md); -j 2 fills the cores
    ranges:                    # each number's valid interval (see the format note at the top)
      seed:                     "[0, inf)"
      torch_threads:            "[1, inf)"
      bank.per_command:         "[1, inf)"
      bank.spacing:             "[1, inf)"
      bank.seed:                "[0, inf)"
      value.hidden:             "[1, inf)"
      eval.episodes_per_task:   "[1, inf)"
      eval.seed:                "[0, inf)"
      train.num_envs:           "[1, inf)"
      train.rollout_steps:      "[1, inf)"
      train.seq_len:            "[1, inf)"
      train.iterations:         "[1, inf)"
      train.segment_iterations: "[1, inf)"
      train.epochs:             "[1, inf)"
      train.minibatches:        "[1, inf)"
      train.gamma:              "[0, 1]"
      train.gae_lambda:         "[0, 1]"
      train.clip:               "(0, inf)"
      train.value_clip:         "[0, inf)"
      train.vf_coef:            "[0, inf)"
      train.ent_coef:           "[0, inf)"
      train.max_grad_norm:      "(0, inf)"
      train.actor_lr:           "(0, inf)"
      train.critic_lr:          "(0, inf)"
      train.weight_decay:       "[0, inf)"
      train.plateau_factor:     "(0, 1)"
      train.plateau_patience:   "[0, inf)"
      train.plateau_threshold:  "[0, inf)"
      train.min_lr:             "[0, inf)"
      train.target_kl:          "[0, inf)"
      train.critic_warmup:      "[0, inf)"
      train.kl_to_il:           "[0, inf)"
      train.reward_clip:        "(0, inf)"
      train.batch_parts:        "[1, 2]"

  # ---------------------------------------------------------------- evaluation (paper Sec. 4, Table 1)
  eval_expert:
    desc: the expert (hybrid turning controller + tracking loop) in closed loop on the evaluation conditions, once; the reference row of every table
    bin: eval_expert
    resources: {cpus: 2}
    deps: [calibrate, rollouts]
    env: [flygym]
    params:                    # the evaluation's one definition: eval reads spec and bank from this stage's eval.json, so both run the same episodes
      num_envs: 8              # our choice: episodes stepped together
      bank: {per_command: 8, spacing: 10, seed: 7000, episodes: per_state}   # held out: each start its own expert episode … → parameters.md#eval-expert-bank
      spec:                    # flypipe_rl::evaluation
        # paper Table 1 (v cm/s, psi rad/s), each times the calibrated (speed_scale, yaw_scale) of calibration.json;
        # the turning demonstration (paper Sec. 4.2: 3 cm/s, 10 rad/s) scaled the same way, so it lies beyond the
        # envelope the grid keeps 10% inside (the expert's own row shows what it manages); gait initiation from rest
        # (CPG magnitudes 0, random phases) at the slow straight command
        conditions:
          - {name: table1_v2_psi0, v: 2, psi: 0, start: walking}
          - {name: table1_v3_psi0, v: 3, psi: 0, start: walking}
          - {name: table1_v3_psi4, v: 3, psi: 4, start: walking}
          - {name: table1_v3_psi7, v: 3, psi: 7, start: walking}
          - {name: turning_demo, v: 3, psi: 10, start: walking}
          - {name: gait_initiation, v: 2, psi: 0, start: rest}
          # paper Fig. 6b (0-680 ms: straight walking, decelerating, pausing, speeding up, turning), then
          # straight walking again to the horizon's end (walk, turn, walk); segments [duration s, v cm/s,
          # psi rad/s], scaled as above; durations our choice (the paper shows the phases, not their
          # lengths). "Pausing" is the slowest command the expert's drive map reaches on this body
          # (its smallest CPG magnitude still walks: v = 0.75 scales to ~0.5 cm/s, the demo map's floor)
          - {name: composite, start: walking, schedule: [[0.16, 3, 0], [0.12, 1.5, 0], [0.12, 0.75, 0], [0.12, 3, 0], [0.16, 3, 7], [0.32, 3, 0]]}
        mirror_turns: true     # our choice: each turn also to the right (psi -> -psi), as trained (rollouts.mirror_turns)
        episodes: 8            # per condition and checkpoint, each from its own start … → parameters.md#eval-expert-spec-episodes
        seed: 5000             # our choice: episode seeds apart from training (ppo.eval 1000, il.closed_loop 1000-3000)
    ranges:                    # each number's valid interval (see the format note at the top)
      num_envs:                 "[1, inf)"
      bank.per_command:         "[1, inf)"
      bank.spacing:             "[1, inf)"
      bank.seed:                "[0, inf)"
      spec.conditions.v:        "[0, inf)"
      spec.conditions.psi:      "(-inf, inf)"
      spec.conditions.schedule: "(-inf, inf)"
      spec.episodes:            "[1, inf)"
      spec.seed:                "[0, inf)"

  eval:
    desc: every trained model and seed, after IL and after PPO, in closed loop on the evaluation conditions (deterministic mean action); per-episode rows and
      per-condition summaries beside the expert's
    bin: eval
    resources: {cpus: 2, mem: 3G}
    deps: [il, ppo, connectome, controls, calibrate, rollouts, eval_expert]   # il, ppo: the instance with the same matrix values … → parameters.md#eval-deps
    env: [flygym, cpu_isa]
    matrix:
      # = il.matrix.model
      model: [flygm, flygm_unweighted, flygm_shared_desc, flygm_shared_desc_unweighted, flygm_no_desc, flygm_no_desc_unweighted, rewired, erdos_renyi, mlp,
              snn, gcn, edgecnn, gat, sage, pna]
      seed: [0, 1, 2]          # = il.matrix.seed
    params:
      torch_threads: 1         # = il.torch_threads
      device: cpu              # = il.device
      num_envs: 8              # our choice: episodes stepped together (the conditions, bank and episode seeds: eval_expert.params)
      states:                  # paper App. E (Figs. 6-7): the neurons' states T x N x C after IL + PPO, neuron_states.safetensors (F16)
        models: [flygm, erdos_renyi]   # paper: FlyGM and the Erdos-Renyi control
        condition: composite           # paper App. E: one long composite sequence … → parameters.md#eval-states-condition
        max_steps: 340                 # paper Fig. 6b: 0-680 ms at the 2 ms control step; at v783 size 139,255 x 32 x 340 F16 = 3.0 GB per instance
    ranges:                    # each number's valid interval (see the format note at the top)
      seed:             "[0, inf)"
      torch_threads:    "[1, inf)"
      num_envs:         "[1, inf)"
      states.max_steps: "[1, inf)"

  # ---------------------------------------------------------------- flight (paper Sec. 4, Fig. 5b, App. "Flight Task"; issue 38)
  # NeuroMechFly with MuJoCo fluid forces, our wing-beat generator and our flight controller: not flybody's body or expert
  # (flybody cannot be installed here; docs/findings/flight.md). Units mm, g, s.
  flight_rollouts:
    desc: the flight expert (feedback to the wing-beat generator's modulations, no training) flown over the flight commands; successful episodes > 100
      control steps as a Parquet dataset, and flight.json (body, task, gains) for the later flight stages
    bin: flight_rollouts
    env: [flygym]
    params:
      body:                    # crates/sim flight/body.rs FlightConfig
        body_pitch_deg: 47.5   # flybody's flight pose
        timestep: 5.0e-5       # flybody's flight physics step (s)
        density: 1.28e-6       # air, g/mm^3 (flybody 0.00128 g/cm^3)
        viscosity: 1.85e-5     # air, g/(mm s) (flybody 0.000185 g/(cm s))
        fluid_coefs: [1.0, 0.5, 1.5, 1.7, 1.0]   # flybody: blunt drag, slender drag, angular drag, Kutta lift, Magnus lift
        wing_mass: 8.0e-6      # flybody's wing (g); NeuroMechFly's mesh gives 2.5e-6
        wing_half_size: [0.005, 0.551, 1.14]   # flybody's wing box and fluid ellipsoid (mm)
        joint_stiffness: 1.0   # flybody 0.01 (cm units) x 100
        joint_damping: 0.777   # flybody's flight task 0.00777 x 100
        joint_armature: 1.0e-4 # flybody 1e-6 x 100
        servo_kp: 2.0e5        # deviation: position servos; flybody's force actuators cannot follow 218 Hz on this body (docs/findings/flight.md)
        servo_kv: 40.0
        leg_tuck: []           # deviation: the legs stay in flygym's tripod pose (flybody retracts them). Our tuck (experiment flight-tuck) is flown by
                               # the expert, but the MLP no longer imitates it at the demo's budget (docs/findings/flight.md)
      task:                    # crates/sim flight/task.rs FlightTask
        duration: 0.6          # paper App. "Flight Task": 0.6 s episodes
        control_step: 2.0e-4   # flybody: 2e-4 s control (4 physics steps)
        max_distance: 20.0     # flybody: more than 2 cm from the reference ends an episode (mm)
        perturb_speed: 20.0    # our choice: start velocity perturbation per component (mm/s)
        perturb_rate: 2.0      # our choice: start angular velocity perturbation per component (rad/s)
        tracking: [0.05, 10.0] # our choice: the expert's tracking loop (rad/mm lateral, 1/s along-track)
        bank: [200.0, 20.0]    # our choice: the expert banks toward the reference (1/s^2 per mm, 1/s per mm/s)
        ref_spacing: 0.01      # our choice: the observation's 6 reference frames 10 ms apart
        reward_margins: [4.0, 0.5]   # flybody: CoM tolerance 0.1 at 0.4 cm; our choice: orientation 0.1 at 0.5 rad
      gains:                   # crates/sim flight/controller.rs Gains; chosen by hand on the free body (docs/findings/flight.md)
        pitch: [1.0, 0.01, 20.0]
        height: [0.2, 0.01, 2.0]
        roll: [0.2, 0.002]     # the tucked legs (experiment flight-tuck) need 0.85 x: their roll inertia is 30% lower
        yaw: [0.05, 0.0005, 0.05]
        speed: [0.004, 0.01]
        limits: [0.5, 0.3, 0.3]
      # paper Fig. 5b: straight flight at 20 cm/s; our choice: hover and 10 cm/s too, so the data cover slower flight (the expert's
      # envelope: straight 0-300 mm/s on every seed, turns only partly: docs/findings/flight.md)
      commands:
        - {speed: 0.0, yaw_rate: 0.0}
        - {speed: 100.0, yaw_rate: 0.0}
        - {speed: 200.0, yaw_rate: 0.0}
      episodes_per_command: 8  # our choice
      heldout_seeds: 2         # our choice: the last 2 repetitions of each command are validation (split val_seed)
      action_std: 0.05         # our choice, as rollouts.action_std: the Gaussian teacher's std in normalised action units
      min_length: 100          # paper Sec. 4: keep only successful episodes exceeding 100 steps
      seed: 0                  # our choice
    ranges:
      body.body_pitch_deg:     "[-90, 90]"
      body.timestep:           "(0, inf)"
      body.density:            "(0, inf)"
      body.viscosity:          "(0, inf)"
      body.fluid_coefs:        "[0, inf)"
      body.wing_mass:          "(0, inf)"
      body.wing_half_size:     "(0, inf)"
      body.joint_stiffness:    "[0, inf)"
      body.joint_damping:      "[0, inf)"
      body.joint_armature:     "[0, inf)"
      body.servo_kp:           "(0, inf)"
      body.servo_kv:           "[0, inf)"
      body.leg_tuck.deg:       "[-360, 360]"
      task:                    "[0, inf)"
      gains:                   "[0, inf)"
      commands.speed:          "[0, inf)"
      commands.yaw_rate:       "(-inf, inf)"
      episodes_per_command:    "[1, inf)"
      heldout_seeds:           "[0, inf)"
      action_std:              "(0, inf)"
      min_length:              "[0, inf)"
      seed:                    "[0, inf)"

  flight_il:
    desc: imitation learning of one model variant and seed from the flight expert's rollouts (the walking IL loss and loop, the paper's flight learning
      rate), then the policy flown next to the expert on held-out starts; training curves, trajectories, the closed-loop report per command
    bin: flight_il
    resources: {cpus: 1, mem: 3G, time: "4:00:00"}
    deps: [connectome, controls, flight_rollouts]
    env: [flygym, cpu_isa]   # cpu_isa: as il (the CSR kernels' clone)
    matrix:
      model: [flygm, mlp]      # issue 38: FlyGM and the MLP on flight (paper Fig. 5b shows FlyGM)
      seed: [0, 1, 2]          # as il
    params:
      torch_threads: "${il.torch_threads}"
      device: "${il.device}"
      policy: "${il.policy}"   # the architectures are the walking ones, written once
      flygm: "${il.flygm}"
      mlp: "${il.mlp}"
      snn: "${il.snn}"
      gnn: "${il.gnn}"
      train:                   # flypipe_nn::il, as il.train except where said
        epochs: 100            # as il: the best-validation epoch is kept
        batch_size: 16
        seq_len: 8             # our choice: as il (a beat is ~23 control steps)
        burn_in: 0
        order: shuffled
        lr: 1.0e-5             # paper App. "Flight Task": learning rate 1e-5
        weight_decay: 0.01
        decay_on: weights
        grad_clip: 1.0
        alpha: 1.0
        lambda0: 10.0
        lambda_steps: 100.0
        plateau_factor: 0.5
        plateau_patience: 5
        plateau_threshold: 1.0e-4
        min_lr: 0.0
        val_fraction: 0.2
        split_seed: 0
        max_sequences_per_epoch: 0
        max_val_sequences: 0
        select_by: closed_loop # deviation from il (kl): the epoch whose policy flies best on the check's starts. A lower validation KL did not
                               # mean better flight: the demo MLP's val KL fell 4.14 -> 3.30 over epochs 2-6 while its check success fell 5/6 -> 0/6
                               # (docs/findings/flight.md "Which epoch flies")
        kl_direction: policy_expert
        balance: blocks        # our choice, as il: the wings' 6 values and the frequency weigh alike
        split: dataset         # validate on flight_rollouts' held-out episodes (split val_seed)
        closed_loop_every: 1   # the check after every epoch (select_by: closed_loop)
        ema: 0.0               # our choice: no weight averaging
        batch_parts: 1
      dagger:                  # flypipe_rl::dagger on flight (flypipe_rl::flight::FlightLoop): the policy flies, the expert labels every step
        rounds: 0
        episodes_per_task: 4   # roll-outs per command per round
        beta: 0.5              # as il.dagger
        beta_decay: 0.5
        epochs_per_round: 2
        min_steps: 8
        seed: 3000             # round r's episode seeds: (seed + 7919 r) * 1_000_003 + i, apart from the rollouts' and the evaluation's
        keep: round
        focus: 0               # not used by flight
      eval:                    # flypipe_rl::flight: the policy and the expert on the same held-out starts
        episodes_per_command: 4   # our choice
        seed: 500000000        # our choice: far from flight_rollouts' episode seeds (the stage refuses an overlap)
        num_envs: 4            # episodes through one batched forward pass
      check:                   # the closed-loop check during training: DAgger's round reports, and the epoch choice under train.select_by: closed_loop
        episodes_per_command: 2   # our choice: 1 per command chose a worse epoch (2 of 12 held-out starts against 10: findings)
        seed: 600000000        # our choice: apart from the rollouts' and the evaluation's seeds (the stage refuses an overlap)
        num_envs: 4
    ranges:
      seed:              "[0, inf)"
      train.epochs:      "[1, inf)"
      train.batch_size:  "[1, inf)"
      train.seq_len:     "[1, inf)"
      train.burn_in:     "[0, inf)"
      train.lr:          "(0, inf)"
      train.weight_decay: "[0, inf)"
      train.grad_clip:   "(0, inf)"
      train.alpha:       "[0, inf)"
      train.lambda0:     "[0, inf)"
      train.lambda_steps: "(0, inf)"
      train.plateau_factor: "(0, 1)"
      train.plateau_patience: "[0, inf)"
      train.plateau_threshold: "[0, inf)"
      train.min_lr:      "[0, inf)"
      train.val_fraction: "[0, 1)"
      train.split_seed:  "[0, inf)"
      train.max_sequences_per_epoch: "[0, inf)"
      train.max_val_sequences: "[0, inf)"
      train.closed_loop_every: "[0, inf)"
      train.ema:         "[0, 1)"
      train.batch_parts: "[1, 2]"
      dagger.rounds:     "[0, inf)"
      dagger.episodes_per_task: "[1, inf)"
      dagger.beta:       "[0, 1]"
      dagger.beta_decay: "[0, 1]"
      dagger.epochs_per_round: "[1, inf)"
      dagger.min_steps:  "[1, inf)"
      dagger.seed:       "[0, inf)"
      dagger.focus:      "[0, inf)"
      eval.episodes_per_command: "[1, inf)"
      eval.seed:         "[0, inf)"
      eval.num_envs:     "[1, inf)"
      check.episodes_per_command: "[1, inf)"
      check.seed:        "[0, inf)"
      check.num_envs:    "[1, inf)"

  flight_ppo:
    desc: PPO on flight after flight IL for one model and seed (the walking PPO loop on the flight environment, the paper's flight learning rate),
      the policy flown on the held-out starts before and after, the expert beside it
    bin: flight_ppo
    resources: {cpus: 1, mem: 3G, time: "4:00:00"}
    deps: [flight_il, connectome, controls, flight_rollouts]   # one instance per flight_il instance (same matrix values)
    env: [flygym, cpu_isa]
    matrix:
      model: [flygm, mlp]      # = flight_il.matrix.model
      seed: [0, 1, 2]          # = flight_il.matrix.seed
    params:
      torch_threads: "${il.torch_threads}"
      device: "${il.device}"
      value: "${ppo.value}"    # the walking critic
      eval: "${flight_il.eval}"   # the same held-out starts as after IL
      episode_seed: 7000       # our choice: training episodes' seeds, apart from the rollouts', DAgger's and the evaluation's (the stage refuses an overlap)
      train:                   # flypipe_rl::ppo::PpoParams, as ppo.train except where said
        num_envs: 8
        rollout_steps: 64      # 8 x 64 = 512 steps per update: ~1/6 of an episode per env (3,000 steps); episodes run on across updates
        seq_len: 16
        iterations: 24         # 12,288 environment steps per instance: 4 episodes' worth (our choice, as ppo's; far below flybody's flight training)
        segment_iterations: 8
        epochs: 4
        minibatches: 4
        gamma: 0.99
        gae_lambda: 0.95
        clip: 0.2
        value_clip: 0.0
        vf_coef: 0.5
        ent_coef: 0.0
        norm_adv: true
        max_grad_norm: 0.5
        actor_lr: 1.0e-5       # paper App. "Flight Task": learning rate 1e-5
        critic_lr: 1.0e-3
        weight_decay: 0.0
        decay_on: weights
        lr_schedule: linear
        plateau_factor: 0.5
        plateau_patience: 5
        plateau_threshold: 1.0e-4
        min_lr: 0.0
        target_kl: 0.05
        critic_warmup: 2
        kl_to_il: 0.0
        norm_reward: true
        reward_clip: 10.0
        update_obs_norm: true
        batch_parts: 1
    ranges:
      seed:                     "[0, inf)"
      episode_seed:             "[0, inf)"
      train.num_envs:           "[1, inf)"
      train.rollout_steps:      "[1, inf)"
      train.seq_len:            "[1, inf)"
      train.iterations:         "[1, inf)"
      train.segment_iterations: "[1, inf)"
      train.epochs:             "[1, inf)"
      train.minibatches:        "[1, inf)"
      train.gamma:              "[0, 1]"
      train.gae_lambda:         "[0, 1]"
      train.clip:               "(0, inf)"
      train.value_clip:         "[0, inf)"
      train.vf_coef:            "[0, inf)"
      train.ent_coef:           "[0, inf)"
      train.max_grad_norm:      "(0, inf)"
      train.actor_lr:           "(0, inf)"
      train.critic_lr:          "(0, inf)"
      train.weight_decay:       "[0, inf)"
      train.plateau_factor:     "(0, 1)"
      train.plateau_patience:   "[0, inf)"
      train.plateau_threshold:  "[0, inf)"
      train.min_lr:             "[0, inf)"
      train.target_kl:          "[0, inf)"
      train.critic_warmup:      "[0, inf)"
      train.kl_to_il:           "[0, inf)"
      train.reward_clip:        "(0, inf)"
      train.batch_parts:        "[1, 2]"

  flight_snapshots:
    desc: the flying fly rendered offscreen (MuJoCo through EGL) at evenly spaced moments of the first held-out episode of one straight-flight command,
      for the listed models and the expert (paper Fig. 5b); the figures stage lays out the strip. NeuroMechFly with MuJoCo fluid forces, not flybody
    bin: flight_snapshots
    deps: [flight_rollouts, flight_il, flight_ppo]   # flight.json: the body and the task; every flight_il and flight_ppo instance (trajectories.parquet: qpos per step)
    env: [flygym]
    params:
      models: [flygm, mlp]     # our choice: FlyGM and the MLP (first seed each), beside the expert
      checkpoint: ppo          # after IL + PPO, as the walking strips (il: after flight IL)
      speed_mm_s: 200.0        # paper Fig. 5b: straight flight at 20 cm/s (one of flight_rollouts.commands)
      frames: 6                # our choice: moments over the 0.6 s episode, first to last step (~26 wing beats apart)
      size: [320, 240]         # our choice: pixels per frame, as the walking strips
      camera: {distance: 6.5, azimuth_deg: 90, elevation_deg: -15}   # our choice: mm from the centre of mass, from the fly's left side, slightly above
    ranges:
      speed_mm_s:           "[0, inf)"
      frames:               "[1, inf)"
      size:                 "[1, inf)"
      camera.distance:      "(0, inf)"
      camera.azimuth_deg:   "[-360, 360]"
      camera.elevation_deg: "[-90, 90]"

  # ---------------------------------------------------------------- snapshots (paper Figs. 4-6: the fly at chosen moments)
  snapshots:
    desc: the fly rendered offscreen (MuJoCo through EGL; Mesa's software renderer without a GPU) at evenly spaced moments of the first episode of chosen
      evaluation conditions, for the listed models and the expert; the figures stage lays out the strips
    bin: snapshots
    deps: [eval, eval_expert, rollouts]   # every eval instance (trajectories.parquet: qpos per step); rollouts: the body's physics options
    env: [flygym]
    params:
      models: [flygm, mlp]     # our choice: FlyGM and the MLP (first seed each), beside the expert
      checkpoint: ppo          # after IL + PPO, what the paper shows
      conditions: [table1_v3_psi0, gait_initiation, turning_demo, composite]   # paper Figs. 4-5 … → parameters.md#snapshots-conditions
      frames: 6                # our choice: moments per strip, evenly spaced over the horizon (first to last step)
      size: [320, 240]         # our choice: pixels per frame (MuJoCo's default offscreen buffer is 640 x 480)
      camera: {distance: 7.0, azimuth_deg: 120, elevation_deg: -30}   # our choice: mm from the thorax … → parameters.md#snapshots-camera
    ranges:                    # each number's valid interval (see the format note at the top)
      frames:               "[1, inf)"
      size:                 "[1, inf)"
      camera.distance:      "(0, inf)"
      camera.azimuth_deg:   "[-360, 360]"
      camera.elevation_deg: "[-90, 90]"

  # ---------------------------------------------------------------- tables (paper Table 1, App. F, G, H)
  tables:
    desc: the paper's tables as Markdown and LaTeX (Table 1 after IL + PPO and after IL alone, SNN, ablations, Eval KL and return), the paper's numbers beside
      ours, the best per column in bold, captions naming data source, body, grid, profile and seeds
    bin: tables
    deps: [eval, eval_expert, il, flight_il, flight_ppo]   # every instance of eval, il, flight_il and flight_ppo
    publish: paper-tables

  # ---------------------------------------------------------------- figures (paper Figs. 2, 3, 6-8; trajectories)
  figures:
    desc: the paper's figures the outputs support (Fig. 2a/2b the aggregated graph and the layout, Fig. 3 IL curves across topologies, PPO curves, top-down
      thorax paths per evaluation condition, Figs. 6a/6c/7 the App. E representation analysis, Fig. 8 coxa kinematics), PNG and SVG with the same bytes on
      every run
    bin: figures
    deps: [il, ppo, eval, eval_expert, connectome, layout, snapshots, flight_il, flight_ppo, flight_snapshots]   # every instance; connectome: the graph … → parameters.md#figures-deps
    params:
      representation:          # paper App. E (flypipe_repr::Params)
        clip_low: 5.0          # paper App. E: clip to the 5th-95th percentile
        clip_high: 95.0
        # paper App. E: stratified downsampling thresholds
        caps: {sensory: 400, ascending: 200, optic: 1500, central: 400, visual_projection: 120, visual_centrifugal: 120,
               descending: 120, motor: 100, endocrine: 60}
        default_cap: 120       # our choice: a class the paper does not list (none in v783) keeps at most the median cap
        beta: 0.7              # paper App. E: S = beta cos + (1 - beta) d
        similarity: literal    # paper App. E as written (adds the normalised distance d); also affinity … → parameters.md#figures-representation-similarity
        seed: 0                # our choice: the downsampling's seed
    publish: figures
    ranges:                    # each number's valid interval (see the format note at the top)
      representation.clip_low:    "[0, 100]"
      representation.clip_high:   "[0, 100]"
      representation.caps:        "[1, inf)"
      representation.default_cap: "[1, inf)"
      representation.beta:        "[0, 1]"
      representation.seed:        "[0, inf)"

  # ---------------------------------------------------------------- report (the study in the paper's order)
  report:
    desc: the literate report, self-contained HTML (figures inlined, no network) and Markdown, every figure and table with its provenance (stage, cache key,
      parameters, input hashes, code identity, library versions), what differs from the paper (generated from this configuration) and the wall time per
      stage
    bin: report
    # every instance: their manifests are the provenance
    deps: [connectome, controls, layout, calibrate, rollouts, il, ppo, eval_expert, eval, snapshots, flight_rollouts, flight_il, flight_ppo, flight_snapshots, tables, figures]
    experiments: true   # a section per named experiment (experiments/*.yaml) with its last run's metrics, or its command
    publish: report

profiles:
  toy:                         # CI: minutes on 2 cores
    synthetic.neurons: 300       # a few hundred neurons
    synthetic.mean_degree: 25    # ~4.2 edges per neuron at threshold 5
    calibrate.cpg_freqs: [12]
    calibrate.ms: [0.6, 1.2]
    calibrate.deltas: [0.0, 0.6]
    calibrate.measure_steps: 60
    calibrate.repeats: 1
    rollouts.walk: {episode_steps: 120}   # just over min_length (maps merge into the defaults)
    rollouts.episodes_per_command: 1
    rollouts.starts: [walking]
    rollouts.mirror_turns: false
    rollouts.heldout_seeds: 0    # one repetition per command: validation is the held-out command between the two
    il.matrix.seed: [0]
    il.flygm: {channels: 8, enc_dim: 8, descriptor_dim: 4, psi_hidden: [8], dec_hidden: [32]}
    il.mlp: {hidden: [64, 64, 64, 64]}
    il.snn: {widths: [16, 64, 64, 64, 64]}
    il.train: {epochs: 8, batch_size: 8, lr: 3.0e-3, max_sequences_per_epoch: 64, ema: 0.0}   # our choice: a larger lr … → parameters.md#profiles-toy-il-train
    il.closed_loop: {num_envs: 2, bank: {per_command: 2}, report: {episodes_per_task: 1}}   # CI: two 120-step episodes for the report
    ppo.matrix.seed: [0]
    ppo.bank: {per_command: 2}
    ppo.value: {hidden: [64, 64]}
    # CI: 768 environment … → parameters.md#profiles-toy-ppo-train
    ppo.train: {num_envs: 4, rollout_steps: 32, seq_len: 8, iterations: 6, segment_iterations: 3, critic_warmup: 2, actor_lr: 1.0e-4}
    eval_expert.bank: {per_command: 2}
    eval_expert.spec: {episodes: 1}   # CI: one 120-step episode per condition and checkpoint
    eval_expert.num_envs: 4
    eval.matrix.seed: [0]
    eval.num_envs: 4
    layout.forceatlas2: {iterations: 50}   # CI: the toy graph keeps ~100 edges over 25 synapses
    flight_rollouts.task: {duration: 0.05}   # CI: 250 control steps per episode (maps merge into the defaults)
    flight_rollouts.commands: [{speed: 200.0, yaw_rate: 0.0}]
    flight_rollouts.episodes_per_command: 3
    flight_rollouts.heldout_seeds: 1
    flight_il.matrix.seed: [0]
    flight_il.train: {epochs: 2, lr: 1.0e-3, max_sequences_per_epoch: 64}   # CI: 8 updates per epoch; a larger lr so that 16 updates move the loss
    flight_il.eval: {episodes_per_command: 2, num_envs: 2}
    flight_ppo.matrix.seed: [0]
    flight_ppo.train: {num_envs: 2, rollout_steps: 32, seq_len: 8, iterations: 10, segment_iterations: 5, critic_warmup: 1}   # CI: 640 steps, an episode end and a reset per env
    il.resources: {cpus: 1}      # under Slurm: two one-CPU jobs at a time on a 2-CPU node, as the local runner's -j 2
    ppo.resources: {cpus: 1}
    eval.resources: {cpus: 1}
  # The demo's sizing (what each model costs on 2 cores, dated measurements) → parameters.md#profiles-demo-sizing
  demo:                        # the default: offline, a laptop-class 2-core machine, real physics, synthetic connectome
    synthetic.neurons: 500       # 500 neurons: the whole demo 48.5 min from a fresh clone (measured, AVX-512); 1,000: 1.5x the cost, no better … → parameters.md#profiles-demo-sizing
    synthetic.mean_degree: 108.4 # v783's per-neuron partner count (~13 edges per neuron at >= 5 at this size)
    # Table 1's models, one seed, the walking schedule, the same for every model; the other models of the study at this budget:
    # `./flypipe -e demo-all-models run` (docs/findings/demo-sizing.md)
    il.matrix.model: [flygm, rewired, erdos_renyi, mlp]
    il.matrix.seed: [0]
    il.flygm: {operator: {rows: in_degree}}   # deviation (paper: the sum of the inputs): each row of W over the neuron's in-degree, every graph alike … → parameters.md#il-flygm-operator-rows
    # The walking schedule (experiments/mlp-walking.yaml): 6 epochs of every sequence, 5 DAgger rounds of focused roll-outs, weight
    # averaging; ~9,900 updates; FlyGM ~20 min per instance here
    il.train: {epochs: 6, batch_size: 8, lr: 1.0e-3, max_sequences_per_epoch: 0, max_val_sequences: 64, ema: 0.998}
    il.dagger: {rounds: 5, episodes_per_task: 2, epochs_per_round: 2, focus: 12}
    il.closed_loop: {report: {episodes_per_task: 8}}   # 96 report episodes (rest and walking starts), next to the expert
    ppo.matrix.model: [flygm, rewired, erdos_renyi, mlp]   # = il.matrix.model
    ppo.matrix.seed: [0]
    ppo.train: {actor_lr: 2.0e-5, iterations: 6, segment_iterations: 3}   # 3,072 environment steps per instance … → parameters.md#profiles-demo-ppo-train
    eval.matrix.model: [flygm, rewired, erdos_renyi, mlp]   # = il.matrix.model
    eval.matrix.seed: [0]
    # Flight at 600 updates per model (the walking IL's demo budget until 2026-12-25): the MLP ~30-40 s and flies 10 of 12 held-out
    # starts on the fma machine (docs/findings/flight.md), FlyGM 1.5 min on the 500-neuron graph (5.5 min on 2,000) and flies none;
    # lr 1e-3 (the paper's 1e-5 does not fly in 4,220 updates)
    flight_il.matrix.seed: [0]
    flight_il.train: {epochs: 2, lr: 1.0e-3, max_sequences_per_epoch: 4800, max_val_sequences: 64}
    flight_ppo.matrix.seed: [0]
    flight_ppo.train: {iterations: 6, segment_iterations: 3}   # 3,072 environment steps per instance, as the demo's ppo
  paper:                       # real FlyWire v783 at the paper's sizes, on a CUDA GPU machine … → parameters.md#profiles-paper
    fetch.enabled: true
    synthetic.enabled: false
    connectome.deps: [fetch]     # real FlyWire v783 tables
    calibrate.physics: {noslip_iterations: 100}   # flygym's file settings, exactly (rollouts.physics follows)
    rollouts.episodes_per_command: 16  # our choice: more data on a bigger machine
    rollouts.walk: {episode_steps: 1000, vision: {enabled: true}}  # our choice: 2 s; the paper's binocular vision
    # the base list and our vision ablation (FlyGM blind to the eye images: table_vision)
    il.matrix.model: [flygm, flygm_unweighted, flygm_shared_desc, flygm_shared_desc_unweighted, flygm_no_desc, flygm_no_desc_unweighted, rewired,
                      erdos_renyi, mlp, snn, gcn, edgecnn, gat, sage, pna, flygm_no_vision]
    # = il.matrix.model
    ppo.matrix.model: [flygm, flygm_unweighted, flygm_shared_desc, flygm_shared_desc_unweighted, flygm_no_desc, flygm_no_desc_unweighted, rewired,
                       erdos_renyi, mlp, snn, gcn, edgecnn, gat, sage, pna, flygm_no_vision]
    # = il.matrix.model
    eval.matrix.model: [flygm, flygm_unweighted, flygm_shared_desc, flygm_shared_desc_unweighted, flygm_no_desc, flygm_no_desc_unweighted, rewired,
                        erdos_renyi, mlp, snn, gcn, edgecnn, gat, sage, pna, flygm_no_vision]
    il.device: cuda              # the model stages on the GPU (scripts/gpu-check measures them first)
    ppo.device: cuda
    eval.device: cuda
    ppo.train: {iterations: 2000, segment_iterations: 50}   # 1,024,000 environment steps per instance … → parameters.md#profiles-paper-ppo-train
    # Slurm resources at v783 size: our estimates, not measured at this size (the demo's peaks are
    # in executor.resources); one GPU per model-stage job.
    connectome.resources: {mem: 16G}             # the 16.8M-row no-threshold edge table, parsed and aggregated
    controls.resources: {mem: 16G}
    layout.resources: {cpus: 8, mem: 8G}
    il.resources: {cpus: 8, mem: 32G, gpus: 1, time: "2-00:00:00"}
    ppo.resources: {cpus: 8, mem: 32G, gpus: 1, time: "2-00:00:00"}
    eval.resources: {cpus: 8, mem: 16G, gpus: 1, time: "1-00:00:00"}
    # Flight at the paper's sizes: the devices follow il.device (flight_il's and flight_ppo's `${il.device}`). PPO with the walking
    # paper budget: 1,024,000 environment steps per instance = 341 episodes of 0.6 s (3,000 control steps), 42 per environment, so
    # episodes end during training (the default's 12,288 steps end none but by termination); ~2 h per instance on one H100 if a
    # flight step costs what a walking step does (an estimate, not measured: model-costs.md). flybody trains flight with more.
    flight_ppo.train: {iterations: 2000, segment_iterations: 50}
    flight_il.resources: {cpus: 8, mem: 32G, gpus: 1, time: "2-00:00:00"}
    flight_ppo.resources: {cpus: 8, mem: 32G, gpus: 1, time: "2-00:00:00"}
