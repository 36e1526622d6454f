"""Where the linear state filter's single-run consistency comes from, state by state (a bench).

    python bench/bench_filter_consistency.py [--duration 50] [--vessel NAME ...] [--seed N ...]

For each linear vessel in the sea of test/test_state_filter.py's single-run checks and each
seed (sea, IMU draws and noise), one core run, its emulated IMUs and potentiometers, and the
linear filter as the estimator node builds it (``make_state_filter``) in three set-ups:

- ``shipped``: the IMUs' anti-alias filters as a moment expansion in the rows, R white;
- ``coloured noise``: the anti-alias filters as states, each sample's noise a state of its own
  (``antialias_states=True, antialias_noise='state'``: the noise as coloured as the IMU puts it
  out);
- ``coloured noise, no floor``: the same with ``disturbance_floor=0`` (no disturbance on a dof
  the sea does not reach).

Printed per set-up: the motion states' time-averaged NEES and the NIS against their 95 %
bounds for the independent samples in each series (as the tests judge them), the cabin heave
rms error, the wall time of the run as a ratio to the shipped set-up's, and per dof the mean
e^2/P of its displacement and rate (1 when the filter's variance is the error's). A filter can
pass the NEES with heave too pessimistic and pitch too optimistic: the table shows which.
"""
import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from sealab_ros.core import state_filter as sf  # noqa: E402
from sealab_ros.core.filter_trial import core_run, trial_filter  # noqa: E402

#: vessel: (scenario, sea changes), as test/test_state_filter.py CASES.
CASES = {'fridsma_cabin': ('fridsma_regular_head', None),
         'rescue_catamaran': ('default', {'hs': 0.15}),
         'wamv16': ('wamv16_survey', {'hs': 0.15})}
SETUPS = (('shipped', {}),
          ('coloured noise', {'antialias_states': True, 'antialias_noise': 'state'}),
          ('coloured noise, no floor', {'antialias_states': True, 'antialias_noise': 'state',
                                        'disturbance_floor': 0.0}))
SETTLE = 10.0


def run(core, filter_args):
    """The shipped linear filter with filter_args over one CoreRun (every set-up of a vessel
    and seed reads the same one)."""
    sc, model, result = core.scenario, core.model, core.result
    filt, sensors, _, _ = trial_filter(core, 'kf', **filter_args)
    start = time.perf_counter()
    out = sf.run_filter_offline(filt, result, sensors)
    wall = time.perf_counter() - start
    sel = result.t >= SETTLE
    motion, nis = out.nees_motion[sel], out.nis[sel]
    dim_z = float(out.nis_dim[sel].mean())
    error = out.x[sel][:, out.checked] - out.truth[sel]
    ratio = np.mean(error ** 2 / out.variances[sel], axis=0)[:out.motion_dim]
    cabin = model.dof_index(model.spec.cabin + '.heave')
    return dict(
        motion=float(motion.mean()), dim=out.motion_dim,
        motion_bounds=sf.chi2_bounds(out.motion_dim, sf.independent_samples(motion)),
        nis=float(nis.mean()), dim_z=dim_z,
        nis_bounds=sf.chi2_bounds(dim_z, sf.independent_samples(nis)),
        heave_error=out.rms_error(cabin, SETTLE), wall=wall, labels=model.dof_labels,
        seed=sc.seed,
        q_ratio=ratio[:model.n], v_ratio=ratio[model.n:])


def mark(value, bounds):
    return 'in' if bounds[0] <= value <= bounds[1] else ('LOW' if value < bounds[0] else 'HIGH')


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=50.0, help='simulated s per run')
    parser.add_argument('--vessel', action='append', choices=sorted(CASES),
                        help='vessels to run (default: all)')
    parser.add_argument('--seed', action='append', type=int,
                        help="seeds to run (default: the scenario's)")
    args = parser.parse_args()
    for vessel in args.vessel or sorted(CASES):
        for seed in args.seed or [None]:
            report(vessel, args.duration, seed)


def report(vessel, duration, seed):
    scenario, sea = CASES[vessel]
    core = core_run(scenario, duration, seed=seed, sea=sea)
    rows = []
    for name, filter_args in SETUPS:
        print(f'{vessel}, seed {seed}: {name} ...', file=sys.stderr, flush=True)
        rows.append((name, run(core, filter_args)))
    base = rows[0][1]['wall']
    print(f'\n{vessel}, seed {rows[0][1]["seed"]}, {duration:g} s from rest, figures after '
          f'{SETTLE:g} s')
    print(f'{"set-up":26s} {"motion NEES (dim)":>18s} {"95 % bound":>14s} {"NIS (dim)":>13s} '
          f'{"95 % bound":>14s} {"heave err":>10s} {"time":>6s}')
    for name, r in rows:
        mb, nb = r['motion_bounds'], r['nis_bounds']
        print(f'{name:26s} {r["motion"]:9.2f} ({r["dim"]:2d}) {mark(r["motion"], mb):>4s} '
              f'{mb[0]:6.2f}-{mb[1]:<6.2f} {r["nis"]:6.2f} ({r["dim_z"]:4.1f}) '
              f'{mark(r["nis"], nb):>4s} {nb[0]:6.2f}-{nb[1]:<6.2f} '
              f'{1e3 * r["heave_error"]:7.3f} mm {r["wall"] / base:5.1f}x')
    print(f'  e^2/P per dof, displacement / rate ({" | ".join(n for n, _ in rows)}):')
    for k, label in enumerate(rows[0][1]['labels']):
        cells = ' | '.join(f'{r["q_ratio"][k]:5.2f} / {r["v_ratio"][k]:5.2f}' for _, r in rows)
        print(f'  {label:24s} {cells}')


if __name__ == '__main__':
    main()
