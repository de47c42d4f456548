"""The same FlyGM step in PyTorch (torch.sparse CSR), for the ratio against `flygm_step`.

Run with a full torch 2.13.0 (the project's CPU-minimal wheel cannot be imported), e.g. a
throwaway venv outside the repo with `pip install torch==2.13.0 safetensors numpy pyarrow`:

    python crates/nn/benches/flygm_torch.py GRAPH_DIR [threads] [batches] [seq] [reps]

GRAPH_DIR is a connectome stage folder (`flygm_step` caches one under
target/tmp/flypipe-nn-graph-<n>/connectome). Same architecture and sizes as `flygm_step`:
C = 32, K = 4, d_enc = 32, D = 16, f_psi [32], decoder [256], obs 224, act 48, He init; the
backward of W H uses a precomputed CSR of W^T (a torch.autograd.Function), as flypipe does;
`autograd` rows use torch's own backward of sparse.mm for comparison.
"""
import sys, time, math
import numpy as np
import torch
import pyarrow.parquet as pq
from safetensors.numpy import load_file

OBS, ACT, C, K, DENC, D, HID, DEC = 224, 48, 32, 4, 32, 16, 32, 256


def csr(d):
    n, m = (int(x) for x in d["shape"])
    return torch.sparse_csr_tensor(torch.from_numpy(d["indptr"].astype(np.int32)), torch.from_numpy(d["indices"]),
                                   torch.from_numpy(d["values"]), (n, m))


class WH(torch.autograd.Function):
    @staticmethod
    def forward(ctx, h, w, wt):
        ctx.wt = wt
        return torch.sparse.mm(w, h)

    @staticmethod
    def backward(ctx, g):
        return torch.sparse.mm(ctx.wt, g.contiguous()), None, None


def lin(i, o):
    b = math.sqrt(2.0) * math.sqrt(3.0 / i)
    return torch.nn.Parameter(torch.empty(o, i).uniform_(-b, b)), torch.nn.Parameter(torch.zeros(o))


class FlyGM(torch.nn.Module):
    def __init__(self, w, wt, aff, eff, custom):
        super().__init__()
        self.w, self.wt, self.aff, self.eff, self.custom = w, wt, aff, eff, custom
        n = w.shape[0]
        self.enc_w, self.enc_b = lin(OBS, DENC)
        self.g_w, self.g_b = lin(C + DENC, C)
        self.eta = torch.nn.Parameter(torch.randn(n, D))
        self.p0_w, self.p0_b = lin(C + D, HID)
        self.p1_w, self.p1_b = lin(HID, C)
        self.d_w, self.d_b = lin(len(eff) * C, DEC)
        self.m_w, self.m_b = lin(DEC, ACT)
        self.s_w, self.s_b = lin(DEC, ACT)

    def step(self, x, h):
        n, b, _ = h.shape
        xe = torch.relu(x @ self.enc_w.T + self.enc_b)
        gx = xe @ self.g_w[:, C:].T + self.g_b
        psi_eta = self.eta @ self.p0_w[:, C:].T + self.p0_b
        ha = h.index_select(0, self.aff)
        h = h.index_copy(0, self.aff, torch.tanh(ha @ self.g_w[:, :C].T + gx.unsqueeze(0)))
        for _ in range(K):
            hf = h.reshape(n, b * C)
            m = (WH.apply(hf, self.w, self.wt) if self.custom else torch.sparse.mm(self.w, hf)).view(n, b, C)
            z = torch.relu(m @ self.p0_w[:, :C].T + psi_eta.unsqueeze(1))
            h = torch.tanh(z @ self.p1_w.T + self.p1_b)
        y = h.index_select(0, self.eff).permute(1, 0, 2).reshape(b, -1)
        y = torch.relu(y @ self.d_w.T + self.d_b)
        return y @ self.m_w.T + self.m_b, torch.nn.functional.softplus(y @ self.s_w.T + self.s_b) + 1e-3, h


def main():
    gdir = sys.argv[1]
    threads = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    batches = [int(b) for b in (sys.argv[3] if len(sys.argv) > 3 else "1,8").split(",")]
    seq = int(sys.argv[4]) if len(sys.argv) > 4 else 8
    reps = int(sys.argv[5]) if len(sys.argv) > 5 else 5
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    d = load_file(f"{gdir}/w.csr.safetensors")
    w = csr(d)
    dt = load_file(f"{gdir}/wt.csr.safetensors")
    wt = csr(dt)
    flow = pq.read_table(f"{gdir}/nodes.parquet", columns=["flow"]).column("flow").to_pylist()
    aff = torch.tensor([i for i, f in enumerate(flow) if f == "afferent"])
    eff = torch.tensor([i for i, f in enumerate(flow) if f == "efferent"])
    print(f"torch {torch.__version__}, threads {threads}, {w.shape[0]} neurons, {w.values().numel()} edges; median of {reps}")
    for custom in (True, False):
        for b in batches:
            model = FlyGM(w, wt, aff, eff, custom)
            obs = [torch.randn(b, OBS) for _ in range(seq)]
            mu, sd = torch.zeros(b, ACT), torch.full((b, ACT), 0.1)
            inf, fb = [], []
            for r in range(reps + 1):
                t = time.perf_counter()
                with torch.no_grad():
                    h = torch.zeros(w.shape[0], b, C)
                    for o in obs:
                        m, s, h = model.step(o, h)
                t_inf = time.perf_counter() - t
                t = time.perf_counter()
                h = torch.zeros(w.shape[0], b, C)
                loss = 0.0
                for o in obs:
                    m, s, h = model.step(o, h)
                    kl = (torch.log(s) - torch.log(sd) + (sd ** 2 + (mu - m) ** 2) / (2 * s ** 2) - 0.5).sum(-1).mean()
                    loss = loss + kl + ((m - mu) ** 2).sum(-1).mean() + ((torch.log(s) - torch.log(sd)) ** 2).sum(-1).mean()
                model.zero_grad()
                loss.backward()
                t_fb = time.perf_counter() - t
                if r > 0:
                    inf.append(t_inf)
                    fb.append(t_fb)
            name = "W^T backward" if custom else "autograd    "
            print(f"torch {name} B={b}  inference {np.median(inf) * 1e3 / seq:8.2f} ms/step  train fwd+bwd {np.median(fb) * 1e3 / seq:8.2f} ms/step")


if __name__ == "__main__":
    main()
