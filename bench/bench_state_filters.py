"""Per-step cost of the state filters: the linear KF and the UKF with and without its
anti-alias states, on the same seeded core runs, as ratios to the KF of the same run.

    python bench/bench_state_filters.py [--duration 10]

For each vessel: a seeded core run at the filter step, its emulated IMUs and strokes, then each
filter over it (``run_filter_offline``, the offline NEES bookkeeping included). Prints the mean
and p99 wall time per 5 ms step, the share of a 200 Hz period, the ratio to the KF and the
heave rms error. Machines are noisy: compare the ratios, not the milliseconds.
"""
import argparse
import dataclasses
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from sealab_ros.core import state_filter as sf  # noqa: E402
from sealab_ros.core import state_ukf  # noqa: E402
from sealab_ros.core.scenario import design_sea_record, load_scenario, sea_record  # noqa: E402
from sealab_ros.core.simulate import simulate  # noqa: E402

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


def seeded_run(scenario, sea, duration, seed=None):
    """A seeded core run of a scenario at the filter step, with its sea changes: (scenario,
    model, result, filter step, IMU mounts, design sea u and u'). ``seed`` None: the
    scenario's own."""
    sc = load_scenario(scenario)
    sc = dataclasses.replace(sc, duration=duration, sea={**sc.sea, **sea},
                             **({'seed': seed} if seed is not None else {}))
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    result = simulate(model, t, u, ud, output_every=sc.control_every)
    _, design_u, design_ud, _ = design_sea_record(sc, model)
    return (sc, model, result, sc.control_every * sc.internal_dt,
            sc.imus or model.mount_names, design_u, design_ud)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=10.0, help='simulated s per run')
    args = parser.parse_args(argv)
    print(f'{"vessel":<18} {"filter":<26} {"states":>6} {"mean ms":>8} {"p99 ms":>7} '
          f'{"of 5 ms":>7} {"x KF":>5} {"heave err mm":>12}')
    for vessel, scenario, sea in CASES:
        sc, model, result, dt, mounts, design_u, design_ud = seeded_run(scenario, sea,
                                                                        args.duration)
        cabin = model.dof_index(model.spec.cabin + '.heave')
        kf_mean = None
        for label, kind, options in FILTERS:
            filt, _, _ = state_ukf.make_state_filter(
                model, dt, design_u, design_ud, sc.internal_dt, kind=kind, mounts=mounts,
                imu=sc.imu_preset, stroke_noise_std=sc.stroke_noise_std, **options)
            sensors = sf.SensorEmulator(model, 1.0 / dt, mounts, sc.imu_preset, seed=sc.seed,
                                        stroke_noise_std=sc.stroke_noise_std,
                                        stroke_range=(filt.stroke_low, filt.stroke_high))
            timed = Timed(filt)
            out = sf.run_filter_offline(filt, result, sensors)
            steps = np.array(timed.times[1:]) * 1e3
            mean = float(steps.mean())
            kf_mean = mean if kf_mean is None else kf_mean
            heave_error = out.rms_error(cabin, 0.3 * args.duration) * 1e3
            print(f'{vessel:<18} {label:<26} {filt.dim_x:>6} {mean:>8.3f} '
                  f'{np.percentile(steps, 99):>7.3f} {mean / (dt * 1e3):>7.0%} '
                  f'{mean / kf_mean:>5.1f} {heave_error:>12.2f}', flush=True)


if __name__ == '__main__':
    main()
