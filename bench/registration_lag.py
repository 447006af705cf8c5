#!/usr/bin/env python3
"""How much a smoother could add to `strata ingest --register` (BENCHMARKS.md, issue 9).

The forward correction (registered minus localized position) is applied as it was at
t + tau instead of t: if a later window's correction helps, a smoother that uses later
windows could reach about the best APE of these shifts.
  bench/registration_lag.py TRUTH.tum LOC.tum REGISTERED.tum
"""
import bisect
import math
import sys


def load(path):
    t, p = [], []
    for line in open(path):
        v = line.split()
        if len(v) < 4 or line.startswith('#'):
            continue
        t.append(float(v[0]))
        p.append([float(x) for x in v[1:4]])
    return t, p


def at(ts, ps, t):
    k = bisect.bisect_left(ts, t)
    if k <= 0:
        return ps[0]
    if k >= len(ts):
        return ps[-1]
    u = (t - ts[k - 1]) / (ts[k] - ts[k - 1])
    return [ps[k - 1][a] + u * (ps[k][a] - ps[k - 1][a]) for a in range(3)]


def main():
    tt, tp = load(sys.argv[1])
    lt, lp = load(sys.argv[2])
    t, reg = load(sys.argv[3])
    truth = [at(tt, tp, x) for x in t]
    loc = [at(lt, lp, x) for x in t]
    corr = [[reg[i][a] - loc[i][a] for a in range(3)] for i in range(len(t))]

    def ape(p):
        return math.sqrt(sum(sum((p[i][a] - truth[i][a]) ** 2 for a in range(3))
                             for i in range(len(t))) / len(t))

    print("localization %.4f m, registered %.4f m" % (ape(loc), ape(reg)))
    for tau in [0, 5, 10, 20, 30, 45, 60]:
        p = [[loc[i][a] + at(t, corr, t[i] + tau)[a] for a in range(3)] for i in range(len(t))]
        print("correction of %2d s later: %.4f m" % (tau, ape(p)))


if __name__ == "__main__":
    main()
