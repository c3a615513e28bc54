"""CVXPY + Clarabel on the benchmark problems exported by `rftca bench --export`
(issue 5), and the comparison table with the Rust timings of `rftca bench --json`.

The SDP is SPEC §3's, posed once with CVXPY parameters (DPP), so each call
times CVXPY's parameter update and the Clarabel solve, not the canonicalisation:

    min λ + Σ εᵢ (uᵢ − u₀ᵢ)²   s.t.  [[I₃, ρM(u), N(u)], [ρM(u)ᵀ, τI_q, 0], [N(u)ᵀ, 0, λ − τ]] ⪰ 0,
    lo ≤ u ≤ hi (lo = hi = hold for surfaces that are not free),

with M(u) = [B₁Wu … B_qWu], N(u) = BWu − d, d = d_alloc (d_des scaled into the
attainable set, issue 9) and εᵢ the exported speed weights on free surfaces.
Usage: bench_cvxpy.py PROBLEMS.json RUST_TIMINGS.json
"""

import json
import sys
import time

import cvxpy as cp
import numpy as np


def percentile(times, p):
    s = sorted(times)
    return s[int(round((len(s) - 1) * p))]


def main():
    problems_path, rust_path = sys.argv[1], sys.argv[2]
    data = json.load(open(problems_path))
    rust = json.load(open(rust_path))
    b = np.array(data["b"])
    b_unc = [np.array(bj) for bj in data["b_unc"]]
    m, q = b.shape[1], len(b_unc)
    u0 = np.array(data["u_neutral"])

    u = cp.Variable(m)
    lam = cp.Variable()
    tau = cp.Variable()
    bw = cp.Parameter((3, m))
    pj = [cp.Parameter((3, m)) for _ in range(q)]
    d = cp.Parameter(3)
    lo = cp.Parameter(m)
    hi = cp.Parameter(m)
    ew = cp.Parameter(m, nonneg=True)
    mcols = cp.hstack([cp.reshape(p @ u, (3, 1), order="F") for p in pj])
    n = cp.reshape(bw @ u - d, (3, 1), order="F")
    lmi = cp.bmat(
        [
            [np.eye(3), mcols, n],
            [mcols.T, tau * np.eye(q), np.zeros((q, 1))],
            [n.T, np.zeros((1, q)), cp.reshape(lam - tau, (1, 1), order="F")],
        ]
    )
    cons = [(lmi + lmi.T) / 2 >> 0, u >= lo, u <= hi, tau >= 0]
    prob = cp.Problem(cp.Minimize(lam + cp.sum(cp.multiply(ew, cp.square(u - u0)))), cons)

    times, rel = [], []
    for k, pr in enumerate(data["problems"]):
        w = np.diag(pr["eff"])
        bw.value = b @ w
        for p, bj in zip(pj, b_unc):
            p.value = pr["rho"] * bj @ w
        d.value = np.array(pr["d_alloc"])
        free = np.array(pr["free"])
        hold = np.array(pr["hold"])
        lo.value = np.where(free, pr["lo"], hold)
        hi.value = np.where(free, pr["hi"], hold)
        ew.value = np.array(pr["epsilon"]) * free.astype(float)
        if k == 0:
            prob.solve(solver=cp.CLARABEL)  # compile once, untimed
        t0 = time.perf_counter()
        prob.solve(solver=cp.CLARABEL)
        times.append((time.perf_counter() - t0) * 1e6)
        if lam.value is not None:
            rel.append(abs(lam.value - pr["lambda"]) / max(abs(pr["lambda"]), 1e-3))

    rows = [(t["method"], t["median_us"], t["p99_us"]) for t in rust if t["class"] == "all"]
    rows.append(("cvxpy+clarabel (Python)", percentile(times, 0.5), percentile(times, 0.99)))
    fast = next(r for r in rows if r[0] == "rftca")
    print(f"problems: {len(data['problems'])}; CVXPY λ vs fast λ: max relative difference {max(rel):.1e}")
    print("| method | median (µs) | p99 (µs) | median / fast rftca |")
    print("|---|---:|---:|---:|")
    for name, med, p99 in rows:
        print(f"| {name} | {med:.1f} | {p99:.1f} | {med / fast[1]:.1f}× |")


if __name__ == "__main__":
    main()
