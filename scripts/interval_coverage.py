#!/usr/bin/env python3
"""How often does each 95 % interval for a mean paired difference cover the true mean,
at the seed counts the reproduction has (n = 5, 10, 15)?

Not part of CI (a few minutes of numpy). The paired differences are drawn from
distributions shaped like the committed stores' own: the centred per-seed differences of
real comparisons (resampled, so their skew and tails are the stores'), a skewed
(lognormal) and a heavy-tailed (Student t, 3 degrees of freedom) shape, and a point mass
at the true mean — most seeds of both groups fail alike — mixed with a spread of the
rest. Each is shifted so that its true mean is known. Methods:

* percentile bootstrap (what `farm compare` printed until now),
* BCa bootstrap,
* studentised bootstrap (bootstrap-t),
* Student t,
* the exact sign-flip permutation test inverted (every mu whose test does not reject at
  5 %, two-sided): at n = 5 the smallest p-value is 2/32 > 0.05, so it never rejects and
  the interval is the whole line — "five seeds cannot decide".

    scripts/interval_coverage.py [--trials 2000] [--resamples 2000] [--stores results/*.sqlite]

Prints a markdown table (docs/REPORTING.md, "Interval coverage"): coverage and median
width relative to the t-interval's, per method, shape and n.
"""

from __future__ import annotations

import argparse
import glob
import itertools
import math
import sqlite3
import sys

import numpy as np


def store_differences(paths):
    """Centred per-seed paired differences of last-100 returns from the stores: for every
    sweep, group (variant and grid point but seed) against every other of its sweep,
    paired by seed, shapes of at least five pairs."""
    shapes = []
    for path in paths:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        rows = db.execute(
            "SELECT s.sweep, COALESCE(s.variant, ''), s.axes, j.seed, m.last100_mean "
            "FROM sweep_jobs s JOIN jobs j ON j.key = s.key JOIN summaries m ON m.job = j.key "
            "WHERE j.status = 'done'").fetchall()
        groups = {}
        for sweep, variant, axes, seed, mean in rows:
            import json
            axes = json.loads(axes)
            axes.pop("seed", None)
            groups.setdefault((sweep, variant, json.dumps(axes, sort_keys=True)), {})[seed] = mean
        by_sweep = {}
        for (sweep, variant, axes), seeds in groups.items():
            by_sweep.setdefault(sweep, []).append(seeds)
        for members in by_sweep.values():
            for a, b in itertools.combinations(members, 2):
                common = sorted(set(a) & set(b))
                if len(common) >= 5:
                    d = np.array([a[s] - b[s] for s in common])
                    if d.std() > 0:
                        shapes.append((d - d.mean()) / d.std())
    return shapes


def sign_flip_interval(d, rng, alpha=0.05, patterns=4000):
    """The exact sign-flip test inverted: the mu whose two-sided p-value is above alpha.
    Every sign pattern up to n = 12, a fixed random 4000 of them past it; p(mu) falls as mu
    moves away from the mean, so each end is found by bisection."""
    n = len(d)
    if n <= 12:
        signs = np.array(list(itertools.product([-1.0, 1.0], repeat=n)))
    else:
        signs = rng.choice([-1.0, 1.0], size=(patterns, n))
        signs[0] = 1.0
    if 2.0 / 2 ** n > alpha:
        return -math.inf, math.inf

    def p_value(mu):
        x = d - mu
        return np.mean(np.abs(signs @ x) >= abs(x.sum()) - 1e-12)

    mean, reach = d.mean(), 10 * (d.std(ddof=1) + 1e-12)
    ends = []
    for direction in (-1.0, 1.0):
        inside, outside = mean, mean + direction * reach
        for _ in range(40):
            mid = 0.5 * (inside + outside)
            if p_value(mid) > alpha:
                inside = mid
            else:
                outside = mid
        ends.append(inside)
    return ends[0], ends[1]


def intervals(d, rng, resamples):
    n = len(d)
    mean = d.mean()
    sd = d.std(ddof=1)
    se = sd / math.sqrt(n)
    from scipy import stats as st  # noqa: F401 (t quantiles)
    t = st.t.ppf(0.975, n - 1)
    out = {"t": (mean - t * se, mean + t * se)}
    idx = rng.integers(0, n, size=(resamples, n))
    boot = d[idx]
    means = boot.mean(axis=1)
    out["percentile"] = tuple(np.quantile(means, [0.025, 0.975]))
    # BCa
    z0 = st.norm.ppf(np.clip(np.mean(means < mean), 1e-6, 1 - 1e-6))
    jack = np.array([np.delete(d, i).mean() for i in range(n)])
    jm = jack.mean()
    num = np.sum((jm - jack) ** 3)
    den = 6.0 * np.sum((jm - jack) ** 2) ** 1.5
    a = num / den if den > 0 else 0.0
    qs = []
    for z in (st.norm.ppf(0.025), st.norm.ppf(0.975)):
        qs.append(st.norm.cdf(z0 + (z0 + z) / (1 - a * (z0 + z))))
    out["BCa"] = tuple(np.quantile(means, qs))
    # bootstrap-t
    sds = boot.std(axis=1, ddof=1)
    ok = sds > 0
    tstar = (means[ok] - mean) / (sds[ok] / math.sqrt(n))
    if len(tstar) > 10:
        qlo, qhi = np.quantile(tstar, [0.025, 0.975])
        out["bootstrap-t"] = (mean - qhi * se, mean - qlo * se)
    else:
        out["bootstrap-t"] = (mean, mean)
    out["sign-flip"] = sign_flip_interval(d, rng)
    return out


def draw(shape, n, rng, store_shapes):
    """n paired differences with true mean 0 (the shapes are centred and scaled)."""
    if shape == "stores":
        base = store_shapes[rng.integers(len(store_shapes))]
        return rng.choice(base, size=n, replace=True) - base.mean()
    if shape == "normal":
        return rng.normal(size=n)
    if shape == "skewed":
        sigma = 1.0
        x = rng.lognormal(0.0, sigma, size=n)
        return (x - math.exp(sigma ** 2 / 2)) / math.sqrt((math.exp(sigma ** 2) - 1) * math.exp(sigma ** 2))
    if shape == "heavy":
        return rng.standard_t(3, size=n) / math.sqrt(3.0)
    if shape == "point mass":
        # 60 % of seeds where both groups fail alike (difference exactly 0), the rest
        # spread and skewed; centred so the true mean is 0.
        fail = rng.random(n) < 0.6
        x = np.where(fail, 0.0, rng.lognormal(0.0, 0.8, size=n))
        p_rest = 0.4 * math.exp(0.32)
        return x - p_rest
    raise ValueError(shape)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=2000)
    parser.add_argument("--resamples", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--stores", nargs="*", default=sorted(glob.glob("results/*.sqlite")))
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    store_shapes = store_differences(args.stores)
    print(f"{len(store_shapes)} store comparisons of >= 5 pairs as shapes", file=sys.stderr)
    methods = ["percentile", "BCa", "bootstrap-t", "t", "sign-flip"]
    shapes = ["stores", "normal", "skewed", "heavy", "point mass"]
    print("| shape | n | " + " | ".join(methods) + " |")
    print("|---|---|" + "---|" * len(methods))
    for shape in shapes:
        for n in (5, 10, 15):
            cover = {m: 0 for m in methods}
            widths = {m: [] for m in methods}
            for _ in range(args.trials):
                d = draw(shape, n, rng, store_shapes)
                if np.ptp(d) == 0:
                    d = d + rng.normal(scale=1e-9, size=n)
                got = intervals(d, rng, args.resamples)
                t_width = got["t"][1] - got["t"][0]
                for m in methods:
                    lo, hi = got[m]
                    cover[m] += lo <= 0.0 <= hi
                    widths[m].append((hi - lo) / t_width if t_width > 0 else math.nan)
            cells = []
            for m in methods:
                w = np.nanmedian(widths[m])
                width = "∞" if math.isinf(w) else f"{w:.2f}"
                cells.append(f"{cover[m] / args.trials:.3f} ({width})")
            print(f"| {shape} | {n} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
