"""Per-step cost of the state filters: the linear KF and the UKF with and without its
anti-alias states, on the same seeded core runs, as ratios to the KF of the same run.

    python bench/bench_state_filters.py [--duration 10]

For each vessel: a seeded core run at the filter step, its emulated IMUs and strokes, then each
filter over it (``run_filter_offline``, the offline NEES bookkeeping included). Prints the mean
and p99 wall time per 5 ms step, the share of a 200 Hz period, the ratio to the KF and the
heave rms error. Machines are noisy: compare the ratios, not the milliseconds.
"""
import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from sealab_ros.core import state_filter as sf  # noqa: E402
from sealab_ros.core.filter_trial import core_run, trial_filter  # noqa: E402

CASES = (('sealab_three_wing', 'sealab_cruise', {'wind_speed_kn': 5.0}),
         ('rescue_catamaran', 'default', {'hs': 0.15}))
FILTERS = (('KF', 'kf', {}), ('UKF', 'ukf', {}),
           ('UKF, contact transform', 'ukf', {'transform': 'contact'}),
           ('UKF, no rate roughness', 'ukf', {'probe_roughness': 0.0}),
           ('UKF, no anti-alias states', 'ukf', {'antialias_states': False}))


class Timed:
    """Wraps a filter's step to time each call."""

    def __init__(self, filt):
        self.filt, self.times = filt, []
        self._step = filt.step
        filt.step = self.step

    def step(self, *args, **kwargs):
        start = time.perf_counter()
        out = self._step(*args, **kwargs)
        self.times.append(time.perf_counter() - start)
        return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=10.0, help='simulated s per run')
    args = parser.parse_args(argv)
    print(f'{"vessel":<18} {"filter":<26} {"states":>6} {"mean ms":>8} {"p99 ms":>7} '
          f'{"of 5 ms":>7} {"x KF":>5} {"heave err mm":>12}')
    for vessel, scenario, sea in CASES:
        run = core_run(scenario, args.duration, sea=sea)
        model, result = run.model, run.result
        cabin = model.dof_index(model.spec.cabin + '.heave')
        kf_mean = None
        for label, kind, options in FILTERS:
            filt, sensors, _, _ = trial_filter(run, kind, told_of_ramp=False, **options)
            timed = Timed(filt)
            out = sf.run_filter_offline(filt, result, sensors)
            steps = np.array(timed.times[1:]) * 1e3
            mean = float(steps.mean())
            kf_mean = mean if kf_mean is None else kf_mean
            heave_error = out.rms_error(cabin, 0.3 * args.duration) * 1e3
            print(f'{vessel:<18} {label:<26} {filt.dim_x:>6} {mean:>8.3f} '
                  f'{np.percentile(steps, 99):>7.3f} {mean / (run.dt * 1e3):>7.0%} '
                  f'{mean / kf_mean:>5.1f} {heave_error:>12.2f}', flush=True)


if __name__ == '__main__':
    main()
