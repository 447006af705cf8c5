#!/usr/bin/env python3
"""Injects a smooth drift into a trajectory, as a GNSS outage would (BENCHMARKS.md, strata slam).

  bench/slam_drift.py IN.tum OUT.tum [--amp 0.4,0.3,0.3] [--from 0.3] [--to 0.7]

Between the fractions --from and --to of the trajectory's time span, the position gets a
half-sine drift amp * sin(pi * s), s going 0 -> 1 over the interval (0 at both ends). If
IN.cov.jsonl exists (strata localize's sidecar), OUT.cov.jsonl is written with the position
variances raised to at least 1 m^2 inside the interval, as the localizer's own covariance
would grow in an outage.
"""
import argparse
import json
import math
import os

ap = argparse.ArgumentParser()
ap.add_argument("inp")
ap.add_argument("out")
ap.add_argument("--amp", default="0.4,0.3,0.3")
ap.add_argument("--from", dest="f0", type=float, default=0.3)
ap.add_argument("--to", dest="f1", type=float, default=0.7)
a = ap.parse_args()
amp = [float(v) for v in a.amp.split(",")]
rows = [l.split() for l in open(a.inp) if l.strip() and not l.startswith("#")]
t_first, t_last = float(rows[0][0]), float(rows[-1][0])
t0 = t_first + a.f0 * (t_last - t_first)
t1 = t_first + a.f1 * (t_last - t_first)


def inside(t):
    return t0 <= t <= t1


with open(a.out, "w") as out:
    for r in rows:
        t = float(r[0])
        if inside(t):
            k = math.sin(math.pi * (t - t0) / (t1 - t0))
            for i in range(3):
                r[1 + i] = repr(float(r[1 + i]) + amp[i] * k)
        out.write(" ".join(r) + "\n")

cov_in = os.path.splitext(a.inp)[0] + ".cov.jsonl"
if os.path.exists(cov_in):
    with open(os.path.splitext(a.out)[0] + ".cov.jsonl", "w") as out:
        for l in open(cov_in):
            j = json.loads(l)
            if inside(j["t"]):
                for i in range(3):
                    j["cov"][7 * i] = max(j["cov"][7 * i], 1.0)
            out.write(json.dumps(j) + "\n")
