"""Agreement statistics on a realistic judge study: the REML ICC and alpha's bootstrap.

    python benchmarks/bench_agreement.py            # 21 judges x 349 trajectories, 3 each
    python benchmarks/bench_agreement.py --items 2000 --judges 60

The design is the one a real study with random assignment gives (k random
judges per trajectory, scores on a 0:10:1 scale). Timed, as medians of
repeated calls (wall clock): :func:`dmirl.ratings.icc_reml` without and with
its profile-likelihood intervals, against the peer statsmodels ``MixedLM``
with crossed variance components (REML, point estimates only) on the same
scores; :func:`dmirl.ratings.alpha_interval` (1000 resamples) against the
``krippendorff`` package computing alpha once, scaled to 1000 resamples. Also
printed: the two fits' variance components (they must agree) and the full
:func:`dmirl.ratings.agreement_summary` (what every refit computes). The
machine's load average is printed: timings are only comparable at the same load.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np

from dmirl.ratings import agreement_summary, alpha_interval, icc_reml


def _median(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def study(n_judges, n_items, k, rng):
    """``(n_judges, n_items)`` ratings, k random judges per item, 0:10:1 scale."""
    a, b = rng.normal(0, 1.5, n_items), rng.normal(0, 0.7, n_judges)
    X = np.full((n_judges, n_items), np.nan)
    for i in range(n_items):
        js = rng.choice(n_judges, k, replace=False)
        X[js, i] = np.clip(np.round(5 + a[i] + b[js] + rng.normal(0, 1, k)), 0, 10)
    return X


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--judges", type=int, default=21)
    ap.add_argument("--items", type=int, default=349)
    ap.add_argument("--k", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    X = study(args.judges, args.items, args.k, np.random.default_rng(0))
    print(f"{args.judges} judges x {args.items} trajectories, {args.k} scores each; "
          f"load average {os.getloadavg()[0]:.1f}")
    t_fit, m = _median(lambda: icc_reml(X, interval=False), args.repeat)
    t_ci, m = _median(lambda: icc_reml(X), args.repeat)
    print(f"icc_reml, point estimates      {1e3 * t_fit:8.1f} ms")
    print(f"icc_reml, with both intervals  {1e3 * t_ci:8.1f} ms   ICC(A,1) {m.icc_a1:.3f} "
          f"[{m.icc_a1_ci[0]:.3f}, {m.icc_a1_ci[1]:.3f}]")
    try:
        import pandas as pd
        import statsmodels.formula.api as smf
    except ImportError:
        print("statsmodels: not installed, no peer")
    else:
        jj, ii = np.nonzero(np.isfinite(X))
        df = pd.DataFrame({"y": X[jj, ii], "item": ii, "judge": jj, "g": 0})

        def peer():
            model = smf.mixedlm("y ~ 1", df, groups="g", re_formula="0",
                                vc_formula={"item": "0 + C(item)", "judge": "0 + C(judge)"})
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return model.fit(reml=True, method=["lbfgs"])

        t_sm, res = _median(peer, max(1, args.repeat // 2))
        vc = dict(zip(res.model.exog_vc.names, res.vcomp))
        print(f"statsmodels MixedLM (peer)     {1e3 * t_sm:8.1f} ms   ratio ours/peer "
              f"{t_fit / t_sm:.2f} (point estimates)")
        print(f"  variances ours  item {m.s2_item:.5f} judge {m.s2_judge:.5f} "
              f"resid {m.s2_resid:.5f}")
        print(f"  variances peer  item {vc['item']:.5f} judge {vc['judge']:.5f} "
              f"resid {res.scale:.5f}")
    t_a, a = _median(lambda: alpha_interval(X, n_boot=1000, rng=0), args.repeat)
    t_o, _ = _median(lambda: alpha_interval(X, "ordinal", n_boot=1000, rng=0), args.repeat)
    print(f"alpha_interval interval, 1000  {1e3 * t_a:8.1f} ms   alpha {a.alpha:.3f} "
          f"[{a.ci[0]:.3f}, {a.ci[1]:.3f}]")
    print(f"alpha_interval ordinal, 1000   {1e3 * t_o:8.1f} ms")
    try:
        import krippendorff
    except ImportError:
        print("krippendorff: not installed, no peer")
    else:
        t_k, _ = _median(lambda: krippendorff.alpha(reliability_data=X,
                                                    level_of_measurement="interval"),
                         args.repeat)
        print(f"krippendorff.alpha once (peer) {1e3 * t_k:8.1f} ms   x1000 = {1000 * t_k:.2f} s; "
              f"ratio ours/peer {t_a / (1000 * t_k):.3f}")
    t_s, _ = _median(lambda: agreement_summary(X), max(1, args.repeat // 2))
    print(f"agreement_summary (a refit's)  {1e3 * t_s:8.1f} ms")


if __name__ == "__main__":
    main()
