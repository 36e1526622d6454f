"""What a damping that changes every step costs the state filter, exact against on its grid.

    PYTHONPATH=. python bench/bench_estimator_damping.py [--duration 10]

The state filter has the damping in force in its model (F, Q by van Loan and H), rebuilt for
every new value (3-8 ms on the shipped vessels, more than the 5 ms step). A continuous law
commands a new value every step, and the damper's first-order lag makes any switching law do
the same. With ``damping_levels`` (state_filter.DAMPING_LEVELS, 64) the model takes the damping
on a grid per damper and a run visits a bounded set of values, which the cache keeps; with 0
every value is taken exactly (the baseline). Each case runs the same seeded closed loop from
the estimate (core/closed_loop.py: law, 15 Hz damper lag, emulated IMUs and potentiometers)
both ways, in the same process, and prints: filter time per step (mean and 99th percentile),
matrix builds (F, Q, B and H, D each count one), the RMS cabin vertical acceleration and the
cabin heave-rate estimate error, and the ratio grid / exact of the filter time.
"""
import argparse
import dataclasses
import sys
import time

import numpy as np

from sealab_ros.core import closed_loop as cl
from sealab_ros.core.scenario import load_scenario, sea_record
from sealab_ros.core.simulate import simulate
from sealab_ros.core.state_filter import DAMPING_LEVELS

CASES = [
    # name, scenario, law spec
    ('fridsma skyhook continuous', 'fridsma_skyhook', None),
    ('fridsma skyhook on-off', 'fridsma_regular_head', {'law': 'skyhook_on_off'}),
    ('rescue skyhook on-off', 'default', {'law': 'skyhook_on_off'}),
    ('rescue skyhook continuous', 'default', {'law': 'skyhook_continuous', 'c_sky': 1200.0}),
]


def run(scenario, law_spec, levels, since):
    model = scenario.model()
    t, u, ud, _ = sea_record(scenario, model)
    spec = law_spec or dict(scenario.control)
    controller = cl.Controller(model, spec, 'estimate', t, u, ud, scenario.control_every,
                               scenario.internal_dt, scenario=scenario, seed=scenario.seed,
                               filter_args={'damping_levels': levels})
    filt = controller.filter
    step, times = filt.step, []

    def timed_step(*args, **kwargs):
        start = time.perf_counter()
        out = step(*args, **kwargs)
        times.append(time.perf_counter() - start)
        return out
    filt.step = timed_step
    result = simulate(model, t, u, ud, controller=controller,
                      control_every=scenario.control_every, output_every=10)
    fig = cl.figures(result, since, controller.estimates)
    distinct = len({tuple(np.round(c, 3)) for c in result.damping})
    return dict(mean=float(np.mean(times)), p99=float(np.percentile(times, 99)),
                builds=filt.matrix_builds, accel=fig.accel_rms, rate=fig.heave_rate_error,
                distinct=distinct)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=10.0, help='seconds per run')
    args = parser.parse_args(argv)
    print('| case | damping model | filter ms/step (mean) | p99 | matrix builds | distinct '
          'damping applied | RMS a_z (m/s^2) | heave-rate error (mm/s) |')
    print('|---|---|---|---|---|---|---|---|')
    ratios = []
    for name, scenario_name, law in CASES:
        scenario = load_scenario(scenario_name)
        scenario = dataclasses.replace(scenario, duration=args.duration)
        since = min(scenario.ramp_time + 1.0, 0.5 * args.duration)
        rows = {}
        for label, levels in (('exact', 0), (f'grid {DAMPING_LEVELS}', DAMPING_LEVELS)):
            rows[label] = r = run(scenario, law, levels, since)
            print(f'| {name} | {label} | {r["mean"] * 1e3:.2f} | {r["p99"] * 1e3:.2f} | '
                  f'{r["builds"]} | {r["distinct"]} | {r["accel"]:.4f} | '
                  f'{r["rate"] * 1e3:.2f} |', flush=True)
        exact, grid = rows['exact'], rows[f'grid {DAMPING_LEVELS}']
        ratios.append(grid['mean'] / exact['mean'])
        print(f'|   | grid / exact | {ratios[-1]:.3f} | {grid["p99"] / exact["p99"]:.3f} | | | '
              f'{grid["accel"] / exact["accel"] - 1:+.2%} | '
              f'{(grid["rate"] - exact["rate"]) * 1e3:+.2f} |', flush=True)
    print(f'\nfilter time on the grid against exact: {min(ratios):.3f}-{max(ratios):.3f} of it')
    return 0


if __name__ == '__main__':
    sys.exit(main())
