#!/usr/bin/env python3
"""Compare two output directories of the same command (demo, faults, bench qp, run, tune) for a
change that must not change behaviour: every JSON value must be equal, timing fields aside
(`*_us`, ratios of timings, load averages, wall times; OSQP's iteration counts, which OSQP adapts
by elapsed time). CSV, Markdown, SVG and model files are compared byte for byte and reported,
since their timing columns differ between any two runs.

usage: python3 scripts/same_outputs.py BASE NEW    (exit 1 when a JSON file differs)"""
import json, os, sys, re
TIMING = re.compile(r'(_us$|_us_|^us_|(^|_)ratio($|_)|load_average|wall|elapsed|_ms$|seconds|duration|per_second)')
# OSQP adapts rho by elapsed time (adaptive_rho_interval = 0), so its iteration counts follow the load.
TIMING_PATHS = re.compile(r'osqp')
def strip(o, path=''):
    if isinstance(o, dict):
        return {k: strip(v, path + '.' + k) for k, v in o.items()
                if not TIMING.search(k) and not (TIMING_PATHS.search(k) and 'iteration' in path + k)}
    if isinstance(o, list):
        return [strip(v, path) for v in o]
    return o
def diff(a, b, p, out):
    if type(a) != type(b): out.append(f"{p}: {a!r} != {b!r}"); return
    if isinstance(a, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b: out.append(f"{p}.{k}: only in one"); continue
            diff(a[k], b[k], f"{p}.{k}", out)
    elif isinstance(a, list):
        if len(a) != len(b): out.append(f"{p}: len {len(a)} != {len(b)}"); return
        for i, (x, y) in enumerate(zip(a, b)): diff(x, y, f"{p}[{i}]", out)
    elif a != b: out.append(f"{p}: {a!r} != {b!r}")
base, new = sys.argv[1], sys.argv[2]
n = bad = 0
for root, _, files in os.walk(base):
    for f in sorted(files):
        rel = os.path.relpath(os.path.join(root, f), base)
        other = os.path.join(new, rel)
        if not os.path.exists(other): print(f"MISSING {rel}"); bad += 1; continue
        if f.endswith('.json'):
            n += 1; out = []
            diff(strip(json.load(open(os.path.join(root, f)))), strip(json.load(open(other))), rel, out)
            if out: bad += 1; print(f"DIFF {rel}: {len(out)} fields, first: " + "; ".join(out[:3]))
        elif f.endswith(('.csv', '.ifm', '.md', '.svg')):
            n += 1
            if open(os.path.join(root, f), 'rb').read() != open(other, 'rb').read():
                print(f"bytes differ: {rel}" + (" (timing columns/lines expected)" if f.endswith(('.md','.csv')) else "")); 
print(f"{n} files compared, {bad} JSON files differ")
sys.exit(1 if bad else 0)
