# Fragment for pipeline.yaml: the connectome stages (issue 3). Merge `stages:` and `profiles:`.
# Data flow: toy/demo: synthetic -> connectome -> controls; paper: fetch -> connectome -> controls.
# `synthetic` and `fetch` write the same file set (FlyWire names) plus source.json
# ({"data_source": "synthetic" | "flywire-v783", ...}); `connectome` reads whichever of the two
# is its one dep (it refuses none or both), so the runner needs per-profile `deps` overrides:
#   profiles.paper: connectome.deps: [fetch]
stages:
  synthetic:
    bin: synthetic
    deps: []
    params:
      neurons: 139255          # v783 proofread neurons (notes: shared/notes/flywire.md)
      mean_degree: 108.4       # v783: 15,091,983 connected pairs / 139,255 neurons, no threshold
      seed: 0                  # our choice: the stand-in is a pure function of this seed
      formats: [csv, feather]  # our choice: both FlyWire forms (Codex CSV.gz, Zenodo Feather)
      feather_compression: lz4 # our choice: what pyarrow writes by default for Feather v2

  fetch:
    bin: fetch
    deps: []
    params:
      mirror: ""               # our choice: "" = the public origins; a folder or http://127.0.0.1:PORT replaces them
      files:                   # name -> pinned sha256 ("" = record on first download, then enforced)
        classification.csv.gz: ""
        neurons.csv.gz: ""
        connections_no_threshold.csv.gz: ""
      retries: 5               # our choice: attempts per file, exponential back-off from 1 s
      timeout_s: 60            # our choice: per-request wait for the response head
      connect_timeout_s: 10    # our choice: a first connection not made in 10 s = offline -> fail at once with instructions
      backoff_ms: 1000         # our choice: first retry back-off, doubling

  connectome:
    bin: connectome
    deps: [synthetic]          # paper profile: [fetch]
    params:
      threshold: 5             # our choice (paper does not state it): FlyWire/Codex and Pospisil 2024 convention; min synapses per (pre,post) pair summed over neuropils; v783 -> 2.70 M edges
      excitatory: [ACh, Glu, Asp, His]  # paper Sec. 3.1: S_exc
      inhibitory: [GABA, Gly]           # paper Sec. 3.1: S_inh; DA, 5-HT, OA (and unknown) are in neither set -> weight 0
      scaling: spectral_radius # our choice (paper silent): effectome view the paper follows (Sec. 3.1, Pospisil 2024); also none | input_total
      spectral_radius: 0.99    # Pospisil et al. 2024: W scaled to spectral radius 0.99
      power_iterations: 200    # our choice: power-iteration steps per spectral-radius estimate
      unlabelled_flow: intrinsic # our choice: neurons with no flow label are neither inputs nor outputs; also drop | error
      isolated: keep           # our choice: keep neurons without edges so V = the proofread v783 set; also drop
      zero_weight_edges: keep  # our choice: edges from modulatory/unknown neurons stay in the topology with W = 0; also drop
      edges: auto              # our choice: feather, else connections_no_threshold.csv.gz, else connections.csv.gz (>= 5 only)

  controls:
    bin: controls
    deps: [connectome]
    params:
      seed: 0                  # our choice
      swaps_per_edge: 10       # our choice (paper: "randomly shuffled edges preserving in/out-degree", count not stated): 10 x |E| double-edge swaps

profiles:
  toy:
    synthetic.neurons: 300       # a few hundred neurons, for CI
    synthetic.mean_degree: 25    # ~4.5 edges per neuron at threshold 5
  demo:
    synthetic.neurons: 2000      # a few thousand neurons: trains on 2 cores in minutes
    synthetic.mean_degree: 108.4 # v783's per-neuron partner count (~19 edges per neuron at >= 5)
  paper:
    connectome.deps: [fetch]     # real FlyWire v783 tables
