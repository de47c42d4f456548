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
#     automatic rustc/platform/libtorch/mujoco ones), publish (copy outputs to a folder), enabled.
#   profiles.NAME: `STAGE.PARAM: value`, `STAGE.matrix.AXIS: [...]`, `STAGE.deps: [...]`,
#     `STAGE.enabled: bool`. An override must match the default's type.
#
# Stages of the study, in order: connectome (fetch or synthetic -> connectome -> controls),
# expert rollouts, IL, PPO, evaluation over the v/psi grid, figures, tables, report. The later
# stages join this file as they are built (issues 4-5 and on).
version: 1
default_profile: demo

stages:
  # ---------------------------------------------------------------- connectome (paper Sec. 3.1, App. D)
  fetch:
    desc: download the FlyWire FAFB v783 tables (paper profile only), verified by checksum
    bin: fetch
    enabled: false             # the paper profile turns it on; toy and demo run offline
    params:
      mirror: ""               # our choice: "" = the public origins; a folder or http://127.0.0.1:PORT replaces them
      files:                   # name -> pinned sha256; "" = the first download records it in data/pins/flywire-v783.json (and says so), later ones must match. Alternative edge source: proofread_connections_783.feather (Zenodo 10676866)
        classification.csv.gz: ""
        neurons.csv.gz: ""
        connections_no_threshold.csv.gz: ""
      retries: 5               # our choice: attempts per file, exponential back-off from 1 s
      timeout_s: 60            # our choice: per-request wait for the response head
      connect_timeout_s: 10    # our choice: a first connection not made in 10 s = offline -> fail at once with instructions
      backoff_ms: 1000         # our choice: first retry back-off, doubling

  synthetic:
    desc: a synthetic stand-in connectome in the FlyWire file formats (toy and demo profiles); always labelled synthetic
    bin: synthetic
    params:
      neurons: 139255          # v783 proofread neurons (shared/notes/flywire.md); profiles shrink it
      mean_degree: 108.4       # v783: 15,091,983 connected pairs / 139,255 neurons, no threshold
      seed: 0                  # our choice: the stand-in is a pure function of this seed
      formats: [csv, feather]  # our choice: both FlyWire forms (Codex CSV.gz, Zenodo Feather)
      feather_compression: lz4 # our choice: what pyarrow writes by default for Feather v2

  connectome:
    desc: the signed synapse graph W (CSR and its transpose), node table, stats, super_class matrix (Fig. 2a data)
    bin: connectome
    deps: [synthetic]          # the paper profile reads [fetch] instead
    params:
      threshold: 5             # our choice (paper does not state it): FlyWire/Codex and Pospisil 2024 convention; min synapses per (pre,post) pair summed over neuropils; v783 -> 2.70 M edges
      excitatory: [ACh, Glu, Asp, His]  # paper Sec. 3.1: S_exc
      inhibitory: [GABA, Gly]           # paper Sec. 3.1: S_inh; DA, 5-HT, OA (and unknown) are in neither set -> weight 0
      scaling: spectral_radius # our choice (paper silent): the effectome view the paper follows (Sec. 3.1, Pospisil 2024); also none | input_total
      spectral_radius: 0.99    # Pospisil et al. 2024: W scaled to spectral radius 0.99
      power_iterations: 200    # our choice: power-iteration steps per spectral-radius estimate
      unlabelled_flow: intrinsic # our choice: neurons with no flow label are neither inputs nor outputs; also drop | error
      isolated: keep           # our choice: keep neurons without edges so V = the proofread v783 set; also drop
      zero_weight_edges: keep  # our choice: edges from modulatory/unknown neurons stay in the topology with W = 0; also drop
      edges: auto              # our choice: feather, else connections_no_threshold.csv.gz, else connections.csv.gz (>= 5 only)

  controls:
    desc: topology controls with the same node table, unit-weighted (paper Sec. 4.1) - degree-preserving rewiring and Erdos-Renyi
    bin: controls
    deps: [connectome]
    params:
      seed: 0                  # our choice
      swaps_per_edge: 10       # our choice (paper: "randomly shuffled edges preserving in/out-degree", count not stated): 10 x |E| double-edge swaps

profiles:
  toy:                         # CI: minutes on 2 cores
    synthetic.neurons: 300       # a few hundred neurons
    synthetic.mean_degree: 25    # ~4.2 edges per neuron at threshold 5
  demo:                        # the default: offline, a laptop-class 2-core machine, real physics, synthetic connectome
    synthetic.neurons: 2000      # a few thousand neurons: trains on 2 cores in minutes
    synthetic.mean_degree: 108.4 # v783's per-neuron partner count (~19 edges per neuron at >= 5)
  paper:                       # real FlyWire v783 at the paper's sizes; a CUDA GPU for training
    fetch.enabled: true
    synthetic.enabled: false
    connectome.deps: [fetch]     # real FlyWire v783 tables
