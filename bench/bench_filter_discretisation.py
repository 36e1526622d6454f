"""What building F and Q for a new damping costs the state filter: van Loan by blocks of
coupled states (state_filter.block_van_loan) against filterpy's van Loan on the whole.

    PYTHONPATH=. python bench/bench_filter_discretisation.py [--repeat 40]

The linear state filter rebuilds F, Q (and B) for every damping value it is told that is not
in its cache (the damping grid, state_filter.DAMPING_LEVELS): under a semi-active law that is
a build in many steps, the p99 of its step time. Most of its states are apart from the motion
(IMU biases and sensor terms; with ``semi_active``, the anti-alias filter states of every IMU
row), so the van Loan exponential need not span them. For each linear vessel, with the
anti-alias filters as states (semi-active) and without, at a damping off the nominal, this
prints the time per build both ways (median of ``--repeat`` calls, same process), their ratio,
the whole transition() build (F, Q and B) and the largest difference of F and Q.
"""
import argparse
import dataclasses
import sys
import time

import numpy as np
from filterpy.common import van_loan_discretization

from sealab_ros.core import state_filter as sf
from sealab_ros.core import state_ukf
from sealab_ros.core.scenario import design_sea_record, load_scenario

CASES = [('rescue catamaran', 'default'), ('fridsma cabin', 'fridsma_regular_head')]


def median_time(call, repeat):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=40)
    args = parser.parse_args(argv)
    dt = 0.005
    print(f'{"case":46s} {"states":>6s} {"blocks":>6s} {"whole ms":>9s} {"blocks ms":>9s} '
          f'{"ratio":>6s} {"build ms":>9s} {"max dF":>8s} {"max dQ/Q":>8s}')
    for label, scenario in CASES:
        sc = load_scenario(scenario)
        model = sc.model()
        _, u, ud, _ = design_sea_record(dataclasses.replace(sc, duration=20.0), model)
        for semi_active in (False, True):
            filt, _, _ = state_ukf.make_state_filter(
                model, dt, u, ud, sc.internal_dt, kind='kf', imu=sc.imu_preset,
                mounts=sc.imus or model.mount_names, semi_active=semi_active)
            filt.set_damping(0.5 * (model.sus_c_min + model.sus_c_max))
            A, G, _, _ = filt.continuous_matrices()
            whole = median_time(lambda: van_loan_discretization(A, G, dt), args.repeat)
            blocked = median_time(lambda: sf.block_van_loan(A, G, dt), args.repeat)

            def build():
                filt._transition_cache.clear()
                filt.transition(dt)
            full_build = median_time(build, args.repeat)
            F0, Q0 = van_loan_discretization(A, G, dt)
            F, Q, blocks = sf.block_van_loan(A, G, dt)
            name = f'{label}, {"semi-active (filter states)" if semi_active else "constant"}'
            print(f'{name:46s} {filt.dim_x:6d} {len(set(blocks)):6d} {whole * 1e3:9.3f} '
                  f'{blocked * 1e3:9.3f} {blocked / whole:6.2f} {full_build * 1e3:9.3f} '
                  f'{np.abs(F - F0).max():8.1e} {np.abs(Q - Q0).max() / np.abs(Q0).max():8.1e}')
            sys.stdout.flush()
    return 0


if __name__ == '__main__':
    sys.exit(main())
