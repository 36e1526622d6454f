"""The hull z accelerometer bias drift of the sealab UKF (docs/estimator.md, item 12).

    python bench/bench_ukf_bias_drift.py [--seed 1] [--wind 5] [--duration 30]
        [--transform contact] [--truth-dt 0.001] [--no-roughness]

One seeded sealab_cruise run (core, open loop) and the UKF told of the ramp, as the tests run
it. Prints the NEES (dim 20) and NIS after 10 s (or half the run), the hull z bias error
(truth - estimate, mm/s^2) with the filter's std at a third, two thirds and the end of the run,
its mean e^2/P, and the cabin heave rms error. ``--truth-dt`` integrates the truth at another
step (0.005: the filter's own, the sea sampled once a step); ``--no-roughness`` zeroes the
rate-roughness noise of wet contacts (item 10), ``--roughness-scale`` scales its std,
``--min-wavelength`` cuts the sea (waves.random_sea_from_spec's ``min_wavelength``). About
40 s per run on a 2-core machine.
"""
import argparse
import dataclasses
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from sealab_ros.core import state_filter as sf  # noqa: E402
from sealab_ros.core.filter_trial import CoreRun, trial_filter  # noqa: E402
from sealab_ros.core.scenario import design_sea_record, load_scenario, sea_record  # noqa: E402
from sealab_ros.core.simulate import simulate  # noqa: E402


def run(seed, duration, truth_dt, transform, roughness=1.0, wind=5.0, min_wavelength=None):
    sc = load_scenario('sealab_cruise')
    sea = {**sc.sea, 'wind_speed_kn': wind}
    if min_wavelength:
        sea['min_wavelength'] = min_wavelength
    sc = dataclasses.replace(sc, duration=duration, sea=sea, seed=seed)
    model = sc.model()
    dt = sc.control_every * sc.internal_dt
    truth_sc = sc if truth_dt == sc.internal_dt else dataclasses.replace(
        sc, internal_dt=truth_dt, output_rate=min(sc.output_rate, 1.0 / truth_dt))
    t, u, ud, _ = sea_record(truth_sc, model)
    result = simulate(model, t, u, ud, dt=truth_dt, output_every=int(round(dt / truth_dt)))
    _, design_u, design_ud, _ = design_sea_record(sc, model)
    run = CoreRun(sc, model, result, dt, list(sc.imus or model.mount_names), design_u,
                  design_ud)
    filt, sensors, _, _ = trial_filter(run, 'ukf', transform=transform)
    filt._rough_gain = filt._rough_gain * roughness     # its std scaled
    out = sf.run_filter_offline(filt, result, sensors)
    settle = min(10.0, duration / 2)
    sel = out.t >= settle
    checked = list(out.checked)
    names = [f'{m}.{a}' for m, a in filt.accel_channels]
    hull_z = [i for i, n in enumerate(names) if n.startswith('hull') and n.endswith('.2')][0]
    col = checked.index(filt.slice_accel_bias.start + hull_z)
    error = out.truth[:, col] - out.x[:, checked[col]]
    std = np.sqrt(out.variances[:, col])
    at = ' '.join(f'{tt:.0f} s {1e3 * error[k]:+.2f} (std {1e3 * std[k]:.2f})'
                  for tt in (duration / 3, 2 * duration / 3, duration)
                  for k in [min(len(out.t) - 1, int(np.searchsorted(out.t, tt)))])
    cabin = model.dof_index(model.spec.cabin + '.heave')
    cut = f', sea cut at {min_wavelength:g} m' if min_wavelength else ''
    print(f'{wind:g} kn, seed {seed}, truth step {truth_dt * 1e3:g} ms, {transform}, '
          f'roughness x{roughness:g}{cut}: NEES {out.nees[sel].mean():.1f}, NIS '
          f'{out.nis[sel].mean():.2f}; hull z bias error mm/s^2 {at}; e^2/P '
          f'{np.mean(error[sel] ** 2 / std[sel] ** 2):.1f}; heave error '
          f'{1e3 * out.rms_error(cabin, settle):.2f} mm', flush=True)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--wind', type=float, default=5.0, help='wind speed (kn)')
    parser.add_argument('--duration', type=float, default=30.0, help='simulated s')
    parser.add_argument('--transform', default='contact', choices=('contact', 'unscented'))
    parser.add_argument('--truth-dt', type=float, default=0.001, help='truth step (s)')
    parser.add_argument('--no-roughness', action='store_true')
    parser.add_argument('--min-wavelength', type=float, default=None,
                        help='cut the sea at this wavelength (m)')
    parser.add_argument('--roughness-scale', type=float, default=1.0,
                        help="factor on the rate roughness's std (0: none)")
    args = parser.parse_args(argv)
    run(args.seed, args.duration, args.truth_dt, args.transform,
        0.0 if args.no_roughness else args.roughness_scale, args.wind, args.min_wavelength)


if __name__ == '__main__':
    main()
