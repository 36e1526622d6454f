"""How well the UKF's unscented transform carries the contacts' kink (sealab_three_wing, 5 kn).

    python bench/bench_ukf_transform.py [--seeds 1,2] [--draws 4000] [--roots 1,2,3]

1. One step, transform against Monte Carlo: at every tenth filter step after 10 s of a 16 s
   seeded run, the posterior N(x, P) is carried one step by the filter's own sigma points and
   by ``--draws`` draws through the same ``propagate``. Prints, per dof, the mean of the
   difference of the two predicted means (with the Monte Carlo standard error and the prior
   std), the variance ratio, and the range of the eigenvalues of P_UT^-1 P_MC over the motion
   block (Q added to both). A transform exact for the kink reads 0 and 1 within the errors.
2. ``--roots``: the filter's NEES (dim 20, mean after 10 s of 30 s) and NIS per seed with the
   sigma points spread along the Cholesky factor of P (the shipped filter), its symmetric
   square root, and its eigenvectors. Same model, same noise, other directions for the kink.

docs/estimator.md item 11 holds the figures (seeds 1-3 on a 2-core machine: about 25 s for
part 1 per seed, 40 s per filter run in part 2).
"""
import argparse
import os
import sys
import time

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from sealab_ros.core import state_filter as sf  # noqa: E402
from sealab_ros.core import state_ukf  # noqa: E402
from sealab_ros.core.filter_trial import core_run, trial_filter  # noqa: E402

SETTLE = 10.0            # s: after the start-up ramp and the filter's own transient
EVERY = 10               # filter steps between compared steps


def symmetric_root(A):
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    return (V * np.sqrt(np.maximum(w, 0.0))) @ V.T


def eigen_root(A):
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    return (V * np.sqrt(np.maximum(w, 0.0))).T      # rows: the principal axes


ROOTS = (('Cholesky (shipped)', None), ('symmetric', symmetric_root),
         ('eigenvectors', eigen_root))


def seeded_filter(seed, duration, root=None):
    """(model, result, UKF told of the ramp, sensors) of a seeded sealab_cruise run at 5 kn."""
    run = core_run('sealab_cruise', duration, seed=seed, sea={'wind_speed_kn': 5.0})
    filt, sensors, _, _ = trial_filter(run, 'ukf')
    if root is not None:
        filt.sigma_point_set = lambda: MerweScaledSigmaPoints(
            filt.dim_x, alpha=state_ukf.UKF_ALPHA, beta=2.0, kappa=state_ukf.UKF_KAPPA,
            sqrt_method=root)
        filt.reset()
    model, result = run.model, run.result
    return model, result, filt, sensors


def transform_against_monte_carlo(seed, draws):
    model, result, filt, sensors = seeded_filter(seed, SETTLE + 6.0)
    kept, step, count = [], filt.step, [0]

    def keeping(t, *args, **kwargs):
        out = step(t, *args, **kwargs)
        count[0] += 1
        if t >= SETTLE and count[0] % EVERY == 0:
            kept.append((filt.kf.x.copy(), filt.kf.P.copy()))
        return out
    filt.step = keeping
    sf.run_filter_offline(filt, result, sensors)
    rng = np.random.default_rng(seed)
    n, ukf, motion = model.n, filt.kf, slice(0, 2 * model.n)
    diff, se, std, ratio, eig = [], [], [], [], []
    for x, P in kept:
        ut = filt.propagate(ukf.points_fn.sigma_points(x, P), filt.dt)
        ut_mean = ukf.Wm @ ut
        d = ut - ut_mean
        ut_cov = (d * ukf.Wc[:, None]).T @ d
        half = rng.standard_normal((draws // 2, len(x))) @ np.linalg.cholesky(
            0.5 * (P + P.T)).T
        mc = filt.propagate(np.vstack([x + half, x - half]), filt.dt)
        mc_cov = np.cov(mc.T)
        diff.append((ut_mean - mc.mean(axis=0))[motion])
        se.append(np.sqrt(np.diag(mc_cov)[motion] / len(mc)))
        std.append(np.sqrt(np.diag(mc_cov)[motion]))
        ratio.append(np.diag(ut_cov)[motion] / np.diag(mc_cov)[motion])
        Q = ukf.Q[motion, motion]
        L = np.linalg.cholesky(ut_cov[motion, motion] + Q)
        W = np.linalg.solve(L, np.linalg.solve(L, mc_cov[motion, motion] + Q).T)
        eig.append(np.linalg.eigvalsh(0.5 * (W + W.T)))
    diff, se, std, ratio, eig = (np.array(a) for a in (diff, se, std, ratio, eig))
    print(f'\nseed {seed}: {len(kept)} steps after {SETTLE:g} s, {draws} draws each')
    print(f'{"state":<24} {"mean(UT - MC)":>14} {"its s.e.":>10} {"prior std":>10} '
          f'{"var UT/MC":>9}')
    for i in range(2 * n):
        label = ('q ' if i < n else 'v ') + model.dof_labels[i % n]
        mean_se = se[:, i].mean() / np.sqrt(len(diff))
        print(f'{label:<24} {diff[:, i].mean():>+14.3e} {mean_se:>10.1e} '
              f'{std[:, i].mean():>10.3e} {ratio[:, i].mean():>9.3f}')
    mean_eig = eig.mean(axis=0)
    print(f'eigenvalues of P_UT^-1 P_MC (motion block, Q added): {mean_eig.min():.2f} .. '
          f'{mean_eig.max():.2f}')


def nees_by_root(seeds, duration=30.0):
    print(f'\n{"square root of P":<20} ' + ' '.join(f'{"seed " + str(s):>19}' for s in seeds)
          + f' {"mean NEES":>10}')
    for label, root in ROOTS:
        figures = []
        for seed in seeds:
            model, result, filt, sensors = seeded_filter(seed, duration, root)
            out = sf.run_filter_offline(filt, result, sensors)
            sel = result.t >= SETTLE
            figures.append((float(out.nees[sel].mean()), float(out.nis[sel].mean())))
        print(f'{label:<20} ' + ' '.join(f'{"NEES %.1f NIS %.2f" % f:>19}' for f in figures)
              + f' {np.mean([f[0] for f in figures]):>10.1f}', flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', default='1,2', help='seeds of part 1 (comma-separated)')
    parser.add_argument('--draws', type=int, default=4000, help='Monte Carlo draws per step')
    parser.add_argument('--roots', default='', help='seeds of part 2 (empty: skip it)')
    args = parser.parse_args(argv)
    start = time.perf_counter()
    for seed in (int(s) for s in args.seeds.split(',') if s):
        transform_against_monte_carlo(seed, args.draws)
    if args.roots:
        nees_by_root([int(s) for s in args.roots.split(',')])
    print(f'\nbench_ukf_transform: {time.perf_counter() - start:.0f} s')


if __name__ == '__main__':
    main()
