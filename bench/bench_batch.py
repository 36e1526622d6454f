"""Batch engine against a loop of solve_ivp runs: JONSWAP realisations of the rescue catamaran.

``--realisations`` (default 1000) seeded JONSWAP bow-sea records (Hs 0.08 m, Tp 2.5 s, 135 deg,
the default scenario's sea at a height where the pontoons stay wet) of ``--duration`` s
(default 600: 600 000 internal steps at the 1 kHz step, t = 0 .. 599.999 s) through
``sealab_ros.core.batch`` (one sweep point, ``--per-task`` realisations integrated together per
task, a process pool over the tasks), keeping only each run's metrics (the run summary: RMS
accelerations, ISO 2631 weighting, MSDV/MSI, strokes, the measured sea). The comparison: scipy's
``solve_ivp(RK45)`` on the same equations and input records (``bench_integrators.ivp_solution``),
at each ``--rtol`` (default 1e-6 and 1e-9, atol = 1e-3 rtol), timed on ``--ivp-sample``
realisations over their first ``--ivp-duration`` s and extrapolated to the full batch (stated
as such; the loop is charged its integration only, not its sea synthesis or metrics).
Accuracy: those realisations' platform heave and acceleration from solve_ivp against the
batch's, and the batch against ``simulate`` (the graph's plant path) over the whole record.
The workers' CPU time is printed too: the machine is shared, so wall time depends on its load.

    python bench/bench_batch.py [--realisations 1000] [--duration 600] [--workers N]
"""
import argparse
import dataclasses
import os
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_integrators import ivp_solution  # noqa: E402

from sealab_ros.core import batch  # noqa: E402
from sealab_ros.core import scenario as scenario_mod  # noqa: E402
from sealab_ros.core.integrators import Integrator  # noqa: E402
from sealab_ros.core.simulate import simulate  # noqa: E402

SEA = {'hs': 0.08, 'tp': 2.5, 'heading_deg': 135.0}
METRICS = ('rms_vertical_accel_g', 'rms_roll_deg', 'iso2631_wk_rms_ms2', 'msi_percent_iso',
           'stroke_max_abs_m', 'sea_measured.hs')


def load():
    one, five, fifteen = os.getloadavg()
    return f'load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores'


def platform_rows(model):
    body = model.spec.body(model.spec.cabin)
    kin = model.point_kinematics(body.name, body.cg)
    return kin.vertical_q


def cpu_seconds():
    """User + system CPU seconds of this process and its finished children."""
    return sum(usage.ru_utime + usage.ru_stime for usage in (
        resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--realisations', type=int, default=1000)
    parser.add_argument('--duration', type=float, default=600.0,
                        help='record length (s); the record holds duration / 1 ms steps')
    parser.add_argument('--per-task', type=int, default=16,
                        help='realisations per task: the shared transfers are formed once per '
                        'task (about 0.4 GB of temporaries per worker at 16)')
    parser.add_argument('--workers', type=int, default=None)
    parser.add_argument('--engine', choices=batch.ENGINES, default='auto')
    parser.add_argument('--ivp-sample', type=int, default=2)
    parser.add_argument('--ivp-duration', type=float, default=30.0)
    parser.add_argument('--rtol', type=float, nargs='+', default=[1e-6, 1e-9],
                        help='solve_ivp tolerances to time (each one a loop estimate)')
    parser.add_argument('--atol-per-rtol', type=float, default=1e-3,
                        help='atol = rtol x this (m, m/s)')
    args = parser.parse_args()
    dt = 1e-3
    sweep = batch.parse_sweep({
        'scenario': 'default', 'duration': args.duration - dt, 'internal_dt': dt,
        'realisations': args.realisations, 'realisations_per_task': args.per_task, 'seed': 0,
        'parameters': {k: [v] for k, v in SEA.items()}}, source='bench_batch')
    scenario = batch.point_scenario(sweep, SEA)
    model = scenario.model()
    n_steps = batch._record_grid(scenario).size
    print(f'{args.realisations} realisations x {n_steps} steps of {dt * 1e3:g} ms '
          f'({n_steps * dt:g} s) of {model.name}, JONSWAP {SEA}; {load()}', flush=True)

    if args.engine != 'auto':
        engine = args.engine
        original = batch.simulate_realisations
        batch.simulate_realisations = lambda sc, seeds, model=None: original(
            sc, seeds, model, engine=engine)
    workers = args.workers or os.cpu_count()
    # The workers' CPU and this process's: a sweep of one task runs in-process, not in a pool.
    cpu_before = cpu_seconds()
    start = time.perf_counter()
    frame = batch.run_sweep(sweep, workers=args.workers, progress=sys.stderr.isatty())
    batch_wall = time.perf_counter() - start
    cpu = cpu_seconds() - cpu_before
    solvers = frame['solver'].value_counts().to_dict()
    print(f'batch: {batch_wall:.1f} s wall for {len(frame)} runs '
          f'({batch_wall / len(frame) * 1e3:.0f} ms per run, '
          f'{len(frame) * n_steps * dt / batch_wall:.0f} simulated s per wall s); solvers '
          f'{solvers}; {load()}', flush=True)
    print(f'  the {workers} workers used {cpu:.1f} CPU s ({cpu / len(frame) * 1e3:.0f} ms per '
          f'run): {cpu / workers:.1f} s of wall on {workers} otherwise idle cores', flush=True)
    for metric in METRICS:
        values = frame[metric].to_numpy()
        half = 1.96 * values.std(ddof=1) / np.sqrt(values.size) if values.size > 1 else np.nan
        print(f'  {metric:<24} mean {values.mean():.5g} +- {half:.2g} (95 %), '
              f'sd {values.std(ddof=1) if values.size > 1 else np.nan:.3g}')

    # solve_ivp on a sample of the same realisations, and the accuracy of both.
    integrator = Integrator(model, dt)
    h_row = platform_rows(model)
    sample = list(range(min(args.ivp_sample, args.realisations)))
    ours = batch.simulate_realisations(scenario, sample, model)
    every = scenario.output_every
    records, dq_sim = [], []
    for seed, mine in zip(sample, ours):
        t, u, ud, _ = scenario_mod.sea_record(dataclasses.replace(scenario, seed=seed), model)
        reference = simulate(model, t, u, ud, dt=dt, output_every=every)
        dq_sim.append(np.abs(mine.q - reference.q).max() / np.abs(reference.q).max())
        records.append((seed, mine, t, u, ud))
    print(f'batch against simulate (the plant node path), every dof over {n_steps * dt:g} s: '
          f'max {max(dq_sim):.1e} of the peak', flush=True)
    for rtol in args.rtol:
        atol = rtol * args.atol_per_rtol
        rates, dz, da = [], [], []
        for seed, mine, t, u, ud in records:
            span = min(args.ivp_duration, t[-1])
            sol, wall, stop = ivp_solution(model, t, u, ud, span, rtol, atol)
            rates.append(wall / span)
            keep = slice(0, stop + 1, every)
            x_ivp = sol.y.T[keep]
            a_ivp = integrator.accelerations(x_ivp, u[keep], ud[keep])
            m = x_ivp.shape[0]
            z_ours, a_ours = mine.q[:m] @ h_row, mine.a[:m] @ h_row
            dz.append(np.abs(x_ivp[:, :model.n] @ h_row - z_ours).max() / np.abs(z_ours).max())
            da.append(np.abs(a_ivp @ h_row - a_ours).max() / np.abs(a_ours).max())
        total = float(np.mean(rates)) * n_steps * dt * args.realisations
        print(f'solve_ivp RK45 rtol {rtol:g} atol {atol:g}: {np.mean(rates):.3f} wall s per '
              f'simulated s (timed on {len(records)} realisations x {span:g} s), extrapolated '
              f'to {args.realisations} x {n_steps * dt:g} s: {total:.0f} s ({total / 3600:.1f} h)'
              f' on one core; ratio {total / batch_wall:.0f}x on wall, {total / cpu:.0f}x per '
              f'CPU second; against the batch over {span:g} s: platform heave {max(dz):.1e}, '
              f'platform vertical acceleration {max(da):.1e} of the peak', flush=True)
    print(f'goal: 1000 x 600 s in < 60 s on {workers} cores and >= 100x; {load()}')


if __name__ == '__main__':
    main()
