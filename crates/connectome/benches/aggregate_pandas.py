"""The same aggregation as the Rust build, with pandas/pyarrow, for the benchmark ratio.

Usage: .venv/bin/python crates/connectome/benches/aggregate_pandas.py DIR
DIR holds classification.csv.gz, neurons.csv.gz and proofread_connections_783.feather
(the folder `cargo bench --bench build_full` generates). Prints wall time and peak RSS.
"""
import resource
import sys
import time

import numpy as np
import pandas as pd
import pyarrow.feather as feather

EXC = {"ACH", "GLUT", "ASP", "HIS"}
INH = {"GABA", "GLY"}

d = sys.argv[1]
t0 = time.perf_counter()
cls = pd.read_csv(f"{d}/classification.csv.gz", usecols=["root_id", "flow", "super_class", "class", "side"])
nts = pd.read_csv(f"{d}/neurons.csv.gz", usecols=["root_id", "nt_type"])
nodes = cls.sort_values("root_id").reset_index(drop=True)
nodes = nodes.merge(nts, on="root_id", how="left")
nodes["index"] = np.arange(len(nodes), dtype=np.int32)
nt = nodes["nt_type"].fillna("").str.upper()
nodes["sign"] = np.where(nt.isin(EXC), 1, np.where(nt.isin(INH), -1, 0)).astype(np.int8)
t_nodes = time.perf_counter()

conn = feather.read_table(f"{d}/proofread_connections_783.feather",
                          columns=["pre_pt_root_id", "post_pt_root_id", "syn_count"]).to_pandas()
t_read = time.perf_counter()
idx = pd.Series(nodes["index"].values, index=nodes["root_id"].values)
conn["pre"] = idx.reindex(conn["pre_pt_root_id"].values).values
conn["post"] = idx.reindex(conn["post_pt_root_id"].values).values
assert not conn["pre"].isna().any() and not conn["post"].isna().any()
conn = conn[conn["pre"] != conn["post"]]
pairs = conn.groupby(["post", "pre"], sort=True)["syn_count"].sum().reset_index()
edges = pairs[pairs["syn_count"] >= 5].copy()
edges["signed"] = nodes["sign"].values[edges["pre"].astype(np.int64).values] * edges["syn_count"].values
# W in CSR order (post, pre) is the groupby order; W^T needs (pre, post).
n = len(nodes)
w_indptr = np.zeros(n + 1, np.int64)
np.add.at(w_indptr, edges["post"].astype(np.int64).values + 1, 1)
w_indptr = np.cumsum(w_indptr)
wt = edges.sort_values(["pre", "post"], kind="stable")
wt_indptr = np.zeros(n + 1, np.int64)
np.add.at(wt_indptr, wt["pre"].astype(np.int64).values + 1, 1)
wt_indptr = np.cumsum(wt_indptr)
t_agg = time.perf_counter()
stats = {
    "neurons_by_flow": nodes["flow"].value_counts().to_dict(),
    "neurons_by_super_class": nodes["super_class"].value_counts().to_dict(),
    "edges": len(edges),
    "synapses": int(edges["syn_count"].sum()),
    "in_degree_max": int(np.diff(w_indptr).max()),
    "out_degree_max": int(np.diff(wt_indptr).max()),
}
t_end = time.perf_counter()
print(f"rows read            {len(conn)}")
print(f"neurons / edges      {n} / {len(edges)}")
print(f"read node tables     {t_nodes - t0:7.2f} s")
print(f"read connection rows {t_read - t_nodes:7.2f} s")
print(f"aggregate+sign+CSR   {t_agg - t_read:7.2f} s  (no spectral scaling)")
print(f"stats                {t_end - t_agg:7.2f} s")
print(f"total                {t_end - t0:7.2f} s")
print(f"peak RSS (ru_maxrss) {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:7.0f} MiB")
