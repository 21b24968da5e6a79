#!/usr/bin/env python3
"""Summarises `twr study robust --json FILE` (issue 10's acceptance): per condition and
target, the best plain strategy (the paper's algorithms) against the best robust
combination (strategy x robust variant), means over the seeds, both after the last
update (the study's case fields) or with --best both at their best update (the drive a
session keeps); and every divergence.

The robust variants are the ones twr offers, `si` and `robust` (the default); the
ablations `gain` and `backoff` (one mechanism alone) and `untracked` (`robust` without
its residual tracking) count too with --all-variants.

Next to the P comparison it prints the pitch's play-to-play scatter: each case's last
drive is played once more (`p_error_repeat`), so sigma = rms(p_error - p_error_repeat)
/ sqrt(2), pooled over the compared cases, is the standard deviation of one play's P at
a fixed drive, and sigma / sqrt(seeds) that of a mean over the seeds; `P margin` is the
robust mean less the best plain mean in units of the latter.

The cases are paired: update n of every case of a seed is that seed's play 100 + n, so
the robust and the plain case meet the same noise, and their difference per seed is
what the drive changed. `paired P diff` is the mean over the seeds of robust P less
plain P, `paired sigma` its standard error (sd of the differences / sqrt(seeds)).

Usage: robust_summary.py FILE [--markdown] [--best] [--all-variants]."""
import json
import math
import sys
from collections import defaultdict
from statistics import mean


BEST = "--best" in sys.argv
OFFERED = ("si", "robust")


def play_sigma(cases):
    """Standard deviation of one play's P at a fixed drive, from each case's repeat."""
    d = [c["p_error"] - c["p_error_repeat"] for c in cases]
    return math.sqrt(sum(x * x for x in d) / (2 * len(d)))


def paired(a, b, key):
    """Mean and standard error over the seeds of a[key] - b[key], paired by seed."""
    bs = {c["seed"]: c[key] for c in b}
    d = [c[key] - bs[c["seed"]] for c in a if c["seed"] in bs]
    m = mean(d)
    se = math.sqrt(sum((x - m) ** 2 for x in d) / (len(d) - 1) / len(d)) if len(d) > 1 else float("nan")
    return m, se


def main():
    path = sys.argv[1]
    md = "--markdown" in sys.argv
    cases = json.load(open(path))["cases"]
    by = defaultdict(list)
    for c in cases:
        by[(c["target"], c["condition"], c["strategy"], c["variant"])].append(c)
    targets = sorted({c["target"] for c in cases}, key=["sine", "road"].index)
    conds = list(dict.fromkeys(c["condition"] for c in cases))
    counted = lambda v: v != "plain" and ("--all-variants" in sys.argv or v in OFFERED)
    diverged = [c for c in cases if c["diverged"] and counted(c["variant"])]
    plain_div = sum(1 for c in cases if c["diverged"] and c["variant"] == "plain")
    n_plain = sum(1 for c in cases if c["variant"] == "plain")
    n_robust = sum(1 for c in cases if counted(c["variant"]))
    rows = []
    ok_all = True
    for t in targets:
        for cond in conds:
            plain = {k[2]: v for k, v in by.items() if k[:2] == (t, cond) and k[3] == "plain"}
            robust = {(k[2], k[3]): v for k, v in by.items() if k[:2] == (t, cond) and counted(k[3])}
            zk, pk = ("z_error_best", "p_error_best") if BEST else ("z_error", "p_error")
            pz = {s: mean(c[zk] for c in v) for s, v in plain.items()}
            pp = {s: mean(c[pk] for c in v) for s, v in plain.items()}
            bz_s = min(pz, key=pz.get)
            bp_s = min(pp, key=pp.get)
            rz = {k: mean(c[zk] for c in v) for k, v in robust.items()}
            rp = {k: mean(c[pk] for c in v) for k, v in robust.items()}
            meets = [k for k in robust if rz[k] <= 1.05 * pz[bz_s] and rp[k] <= pp[bp_s]]
            best = min(meets or robust, key=lambda k: (rz[k] ** 2 + rp[k] ** 2))
            ok = bool(meets)
            ok_all &= ok
            compared = plain[bp_s] + robust[best]
            sigma_mean = play_sigma(compared) / math.sqrt(len(plain[bp_s]))
            margin = (rp[best] - pp[bp_s]) / sigma_mean
            diff, diff_se = paired(robust[best], plain[bp_s], pk)
            rows.append((t, cond, bz_s, pz[bz_s], bp_s, pp[bp_s], best, rz[best], rp[best], pz[bz_s] / rz[best], ok, sigma_mean, margin, diff, diff_se))
    if md:
        print("| target | cond | best plain Z (strategy) | best plain P (strategy) | best robust (strategy/variant) | robust Z | robust P | plain Z / robust Z | P sigma of the mean | P margin | paired P diff | paired sigma | meets |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r[0]} | {r[1]} | {100*r[3]:.3f} ({r[2]}) | {100*r[5]:.4f} ({r[4]}) | {r[6][0]}/{r[6][1]} | {100*r[7]:.3f} | {100*r[8]:.4f} | {r[9]:.2f} | {100*r[11]:.4f} | {r[12]:+.2f} | {100*r[13]:+.5f} | {100*r[14]:.5f} | {'yes' if r[10] else 'no'} |")
    else:
        for r in rows:
            print(r)
    print(f"\nrobust cases diverged: {len(diverged)} of {n_robust}; plain diverged: {plain_div} of {n_plain}")
    for c in diverged:
        print("  diverged:", c["target"], c["condition"], c["strategy"], c["variant"], c["seed"])
    # each mechanism alone: mean over all cases of last-update Z and P, and divergences
    print("\nper variant (mean over conditions, targets, strategies, seeds): Z last, P last, diverged")
    for v in dict.fromkeys(c["variant"] for c in cases):
        cs = [c for c in cases if c["variant"] == v]
        for t in targets:
            ct = [c for c in cs if c["target"] == t]
            print(f"  {v:8} {t:5} Z {100*mean(c['z_error'] for c in ct):.3f} %  P {100*mean(c['p_error'] for c in ct):.3f} %  diverged {sum(c['diverged'] for c in ct)}/{len(ct)}")
    print("\nacceptance met in every condition and target:", ok_all)


if __name__ == "__main__":
    main()
