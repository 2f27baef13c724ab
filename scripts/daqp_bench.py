#!/usr/bin/env python3
"""Solves the QPs that `infeat-sim bench qp` exports with DAQP.

usage: daqp_bench.py DIR/qp [REPEATS]

Reads DIR/qp/NNN.json in order (the benchmark's problem set, see
host-sim/src/bench/qp.rs for the fields) and prints one JSON array with,
per problem, for each form (`slack`, `native_soft`) and start (`cold`;
`warm`: `primal_start` = the previous problem's solution, shifted by one
stage where the benchmark shifts its own warm start): exitflag, objective
(with the constant c0), the median of REPEATS times in microseconds
(DAQP's own `setup_time` + `solve_time`, C code only: the factorisation
of H and the active-set iterations, as infeat's time holds both; no Python
or conversion overhead; `solve_us` the iterations alone), iterations.

The problem is minimise 1/2 x'Hx + g'x + sum_j soft_j dist(a_j x, [bl_j,
bu_j]) s.t. lb <= x <= ub, bl_j <= a_j x <= bu_j for the hard rows. DAQP's
own soft constraints price a violation quadratically, so the exact l1
rows are written with one slack per soft row instead, as for Clarabel and
OSQP: a_j x + s_j >= bl_j, a_j x - s_j <= bu_j, s_j >= 0, cost soft_j s_j.
The slacks make H singular, so DAQP runs proximal-point iterations:
`eps_prox = -1` asks for them where H needs them, with weight 1. (With
DAQP's usual 1e-6 the outer iterations stopped 7e-6 from the optimum on a
slack-form SMPC problem, beyond the comparison's 1e-6; weight 1 reaches it
to 1e-12 at the same time.) `native_soft` gives DAQP the rows as its own
soft constraints instead (see `native_form`): the same problem only where
no soft row is violated at the optimum. DAQP is an active-set method: it
stops at the exact solution of its working set, to its default primal and
dual tolerances, and no tolerance is loosened here. A non-finite objective
(a failed solve) is written as null.
"""
import json
import os
import statistics
import sys

import daqp
import numpy as np

INF = 1e30  # DAQP's "no bound" is any value at or beyond DAQP_INF (1e30)


def bound(v, sign):
    return sign * INF if v is None or abs(v) >= 1e300 else v


def slack_form(q):
    n, m = q["n"], q["m"]
    soft = [j for j in range(m) if q["soft"][j] > 0.0]
    ns = len(soft)
    nv = n + ns
    H = np.zeros((nv, nv))
    H[:n, :n] = np.array(q["H"])
    f = np.zeros(nv)
    f[:n] = q["g"]
    for k, j in enumerate(soft):
        f[n + k] = q["soft"][j]
    rows, upper, lower = [], [], []
    for j in range(m):
        a = np.zeros(nv)
        a[:n] = q["A"][j]
        lo, hi = bound(q["bl"][j], -1), bound(q["bu"][j], 1)
        if q["soft"][j] > 0.0:
            k = n + soft.index(j)
            if lo > -INF:
                r = a.copy()
                r[k] = 1.0
                rows.append(r)
                lower.append(lo)
                upper.append(INF)
            if hi < INF:
                r = a.copy()
                r[k] = -1.0
                rows.append(r)
                lower.append(-INF)
                upper.append(hi)
        else:
            rows.append(a)
            lower.append(lo)
            upper.append(hi)
    # Simple bounds first (DAQP reads the leading entries of the bound
    # vectors as bounds on x when they outnumber the rows of A).
    lb = [bound(v, -1) for v in q["lb"]] + [0.0] * ns
    ub = [bound(v, 1) for v in q["ub"]] + [INF] * ns
    A = np.array(rows) if rows else np.zeros((0, nv))
    bu = np.array(ub + upper)
    bl = np.array(lb + lower)
    sense = np.zeros(len(bu), dtype=np.int32)
    return H, f, A, bu, bl, sense, soft


def native_form(q):
    """The same rows with DAQP's own soft constraints (sense 8) instead of
    slacks: DAQP prices a violation quadratically, so this is the
    benchmark's problem exactly when no soft row is violated at the
    optimum (the objective gap shows where it is not)."""
    n, m = q["n"], q["m"]
    H = np.array(q["H"])
    f = np.array(q["g"])
    A = np.array(q["A"]) if m else np.zeros((0, n))
    bu = np.array([bound(v, 1) for v in q["ub"]] + [bound(v, 1) for v in q["bu"]])
    bl = np.array([bound(v, -1) for v in q["lb"]] + [bound(v, -1) for v in q["bl"]])
    sense = np.zeros(n + m, dtype=np.int32)
    for j in range(m):
        if q["soft"][j] > 0.0:
            sense[n + j] = 8
    return H, f, A, bu, bl, sense


def shifted(x, q):
    """The previous solution moved one stage on, as the benchmark's own
    warm start is (the last stage repeated); slacks start at zero."""
    n = q["n"]
    u = np.array(x[:n])
    if q["shift"]:
        per = 2  # inputs per stage: the benchmark's variables are stage-major
        u = np.concatenate([u[per:], u[-per:]])
    return u


def timed(problem, start, repeats):
    H, f, A, bu, bl, sense = problem
    kwargs = {"eps_prox": -1}
    if start is not None:
        kwargs["primal_start"] = start
    times, solve_times, result = [], [], None
    for _ in range(repeats):
        x, fval, flag, info = daqp.solve(H, f, A, bu, bl, sense.copy(), **kwargs)
        times.append((info["setup_time"] + info["solve_time"]) * 1e6)
        solve_times.append(info["solve_time"] * 1e6)
        result = (x, fval, flag, info)
    x, fval, flag, info = result
    return x, {
        "exitflag": int(flag),
        "objective": float(fval) if np.isfinite(fval) else None,
        "us": statistics.median(times),
        "solve_us": statistics.median(solve_times),
        "iterations": int(info["iterations"]),
    }


def main():
    if len(sys.argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    folder = sys.argv[1]
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    files = sorted(f for f in os.listdir(folder) if f.endswith(".json"))
    out = []
    previous = None
    for name in files:
        with open(os.path.join(folder, name)) as fh:
            q = json.load(fh)
        H, f, A, bu, bl, sense, soft = slack_form(q)
        forms = {
            "slack": ((H, f, A, bu, bl, sense), len(soft)),
            "native_soft": (native_form(q), 0),
        }
        entry = {"name": q["name"]}
        solution = None
        for form, (problem, slacks) in forms.items():
            for mode in ("cold", "warm"):
                start = None
                if mode == "warm" and previous is not None:
                    start = np.concatenate([shifted(previous, q), np.zeros(slacks)])
                x, result = timed(problem, start, repeats)
                if result["objective"] is not None:
                    result["objective"] += q["c0"]
                entry[f"{form}_{mode}"] = result
                if form == "slack" and mode == "cold":
                    solution = list(x[: q["n"]])
        previous = solution
        out.append(entry)
    json.dump(out, sys.stdout)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
