# Issue 5: imitation learning of FlyGM, its topology controls and ablations, the MLP and the SNN
# from the expert rollouts. For the lead to merge into pipeline.yaml (stages: and profiles:).
stages:
  # ---------------------------------------------------------------- imitation learning (paper Sec. 3.2, App. A, E, F)
  il:
    desc: imitation learning of one model variant and seed from the expert rollouts (KL + annealed MSE, AdamW, ReduceLROnPlateau); training curves = Fig. 3 data
    bin: il
    deps: [connectome, controls, rollouts]
    matrix:
      model:                   # flypipe_nn::policy::VARIANTS
        - flygm                          # paper Sec. 3.1: connectome, signed weights, per-neuron descriptors
        - flygm_unweighted               # App. F: unit edge weights
        - flygm_shared_desc              # App. F: descriptors shared per super_class
        - flygm_shared_desc_unweighted   # App. F
        - flygm_no_desc                  # App. F: no descriptors
        - flygm_no_desc_unweighted       # App. F
        - rewired                        # Sec. 4.1: degree-preserving rewiring, unit weights, per-neuron descriptors
        - erdos_renyi                    # Sec. 4.1: matched node and edge counts, unit weights, per-neuron descriptors
        - mlp                            # Sec. 4.1: 4 x 512
        - snn                            # App. E
      seed: [0, 1, 2]          # our choice: the paper reports mean +- std over "multiple runs" (count not stated)
    params:
      torch_threads: 1         # our choice: libtorch intra-op threads per instance; a parameter because results depend on it (dense-product reduction order; measured: MLP checkpoints differ at 1 vs 2), and 1 is also the fastest at demo sizes on a loaded 2-core machine (run instances in parallel with -j instead)
      policy:                  # shared by every model
        norm_clip: 10.0        # our choice (paper: RunningNorm, App. A; clip not stated): CleanRL's observation clip
        norm_eps: 1.0e-8       # our choice: variance floor of RunningNorm
        min_std: 1.0e-3        # our choice: added after the softplus std head so log sigma stays finite
      flygm:                   # FlyGM architecture (paper Sec. 3.1, Alg. 1, App. A); the variant sets topology, weights, descriptors
        channels: 32           # paper App. A: 32 node channels
        rounds: 4              # paper App. A: 4 message-passing layers = K rounds of M = W H per control step, W applied once per round
        enc_dim: 32            # paper Sec. 3.1: d_enc = 32
        descriptor_dim: 16     # our choice (paper: eta_v in R^D, D not stated)
        psi_hidden: [32]       # our choice (paper: "a shared MLP f_psi", widths not stated): [C+D] -> 32 -> ReLU -> C
        psi_output: tanh       # our choice: bounded states like the afferent gate's tanh; also identity
        update: replace        # paper Alg. 1: H[v] <- f_psi([M[v] || eta_v]); also gated (App. A: "gated updates combining previous states and incoming messages")
        inject: once           # paper Alg. 1: the afferent gate once per control step before the K rounds, its "previous state" = H[V_a] left by the previous step (zeros at an episode's start); also every_round
        dec_hidden: [256]      # our choice (paper: "a multi-layer perceptron with ReLU", widths not stated)
        init: he               # our choice: He-uniform, zero bias (measured: PyTorch's default init shrinks the signal ~3x per layer and learns several times slower on the test teacher); also torch
      mlp:
        hidden: [512, 512, 512, 512]  # paper Sec. 4.1; layer pattern of the flybody expert (App. A): Linear -> LayerNorm -> tanh, then Linear -> ELU
      snn:                     # paper App. E (SpikingJelly LIFNode, surrogate.ATan)
        widths: [32, 512, 512, 512, 512]  # paper App. E: Linear(obs->32) -> LIF -> Linear(32->512) -> LIF -> [Linear(512->512) -> LIF] x 3
        tau: 2.0               # paper App. E
        v_threshold: 1.0       # SpikingJelly default
        v_reset: 0.0           # SpikingJelly default (hard reset)
        surrogate_alpha: 2.0   # SpikingJelly ATan default
      train:                   # the IL loop (flypipe_nn::il)
        epochs: 100            # our choice (paper: "trained to convergence"); the best-validation epoch is kept
        batch_size: 16         # our choice: sequences per update (= environments batched along FlyGM's channels)
        seq_len: 8             # our choice (paper: not stated): truncated-BPTT length; the state is reset at each sequence's start (App. E: reset_net per sequence)
        burn_in: 0             # our choice: no state warm-up before a sequence
        lr: 1.0e-4             # paper App. A/E: AdamW, 1e-4 (walking)
        weight_decay: 0.01     # our choice: PyTorch's AdamW default
        grad_clip: 1.0         # our choice (paper App. A: "gradient clipping", norm not stated)
        alpha: 1.0             # our choice (paper Sec. 3.2: "a constant balancing the scale of mu and log sigma", value not stated)
        lambda0: 10.0          # paper App. E: lambda = max(0, 10 (1 - step/100))
        lambda_steps: 100.0    # paper App. E (step = optimizer update)
        plateau_factor: 0.5    # paper App. E: ReduceLROnPlateau factor 0.5
        plateau_patience: 5    # paper App. E: patience 5 (epochs), on validation loss
        plateau_threshold: 1.0e-4  # PyTorch default (relative)
        min_lr: 0.0            # PyTorch default
        val_fraction: 0.2      # our choice: episodes held out for validation (split by episode)
        split_seed: 0          # our choice: one split for every model and seed
        max_sequences_per_epoch: 0  # our choice: 0 = every training sequence each epoch
        max_val_sequences: 0   # our choice: 0 = every validation sequence; else a fixed subset drawn with split_seed

profiles:
  toy:                         # CI: every variant once, tiny widths, a few epochs
    il.matrix.seed: [0]
    il.flygm: {channels: 8, enc_dim: 8, descriptor_dim: 4, psi_hidden: [8], dec_hidden: [32]}
    il.mlp: {hidden: [64, 64, 64, 64]}
    il.snn: {widths: [16, 64, 64, 64, 64]}
    il.train: {epochs: 8, batch_size: 8, lr: 3.0e-3, max_sequences_per_epoch: 64}   # our choice: a larger lr so ~60 updates show learning
  # Demo sizing (measured with `FLYPIPE_BENCH_THREADS=1 cargo bench -p flypipe-nn --bench flygm_step`
  # on the 2-core machine, load average ~4 from other builds; synthetic 2,000-neuron demo graph,
  # 36,790 edges, C = 32, K = 4, obs 224, act 48):
  #   FlyGM training (forward + loss + backward) 61-88 ms per 8-step sequence at B = 1 and
  #   445-521 ms at B = 8: linear in B (no batching gain at this size; f_psi, not W H, dominates);
  #   inference 2.3-3.3 ms per step (B = 1), 19-25 ms (B = 8). MLP 4 x 512: 19-34 ms per 8-step
  #   sequence (B = 1), 30-38 ms (B = 8); SNN 39-46 ms. At 2 threads FlyGM was 5-10x SLOWER under
  #   that load (idle-waiting OpenMP threads), hence torch_threads: 1 and -j 2.
  # The demo dataset (rollouts defaults: 6 commands x 2 starts x 4 episodes x 500 steps, ~24k
  # steps) holds ~2,400 training sequences of 8 steps: one full epoch is ~160 s per FlyGM instance.
  # Budget: IL for every variant and seed should take ~1/4 of the study's hour on 2 cores, leaving
  # the rest to rollouts, PPO and evaluation. With 2 seeds x 10 models:
  #   FlyGM-like instance: 10 epochs x 120 sequences x ~65 ms = 78 s + validation 11 x 64 sequences
  #   (8 batches x 8 steps x ~22 ms = 1.4 s) = 15 s -> ~95 s; 16 of them = ~1,520 core-s;
  #   MLP/SNN: 4 x ~10 s; total ~1,560 core-s = ~13 min wall at -j 2 (one libtorch thread each).
  # Checked end to end (release `il` binary, demo profile, one thread, load ~2.5, demo graph and a
  # TEST dataset of the real shape from `cargo run --release -p stage-il --example demo_inputs`):
  # flygm 70 s, mlp 5.7 s, snn 8.1 s per instance -> 16 x 70 + 4 x 7 = ~1,150 core-s = ~10 min at -j 2.
  # 150 updates = 100 with the annealed MSE (lambda0 = 10 -> 0 over 100, App. E) + 50 KL-only;
  # lr 10x the paper's so the curves move within that many updates.
  demo:
    il.matrix.seed: [0, 1]
    il.train: {epochs: 10, batch_size: 8, lr: 1.0e-3, max_sequences_per_epoch: 120, max_val_sequences: 64}
  paper: {}                    # the defaults above (a GPU: the full v783 graph costs ~1.6 s per training step at B = 1 on this CPU)
