"""How far the best semi-active damper could go: the non-causal bound against passive and laws.

    PYTHONPATH=. python bench/bench_semi_active_bound.py [--screen 20] [--maxiter 60] [--case NAME]

For each case of bench/bench_control.py (same scenarios, durations and windows): the paper's
passive settings (best of them is the reference), the damper's softest and hardest settings,
the causal laws the control bench found best (from the true state, 15 Hz damper lag), and the
non-causal semi-active bound of core/semi_active_bound.py: the damping schedule (one value per
suspension per 5 ms control period, in [c_min, c_max]) that minimises the mean square cabin-cg
vertical acceleration over the window with the whole record known, strokes kept 1 mm inside
the end stops. Starts: best passive, c_min, c_max and the best law's own applied schedule,
``--screen`` L-BFGS-B iterations each; the best start is polished for ``--maxiter`` more and
re-run by the core's simulate() (its figure is the one in the table). 'change' is RMS a_z
against the best passive: -30 % meets the issue's goal. All RMS a_z
as closed_loop.figures measures them (output every 10 internal steps, after ramp + 2 s).
"""
import argparse
import dataclasses
import sys
import time

import numpy as np

from sealab_ros.core import closed_loop as cl
from sealab_ros.core import semi_active_bound as sab
from sealab_ros.core.scenario import load_scenario, sea_record

GOAL = 30.0    # % cut of RMS a_z against the best passive (issue 5)

CASES = [
    # name, scenario, duration (s), paper's passive settings (N s/m), causal laws to run
    ('rescue_jonswap', 'default', 25.0, (221.0, 294.0),
     [('hybrid', {'alpha': 0.5, 'gain': 2.0}), ('clipped_optimal', {'control_weight': 0.01})]),
    ('rescue_impact_0.8Hz', 'rescue_impact_large_heave', 15.0, (221.0, 294.0),
     [('hybrid', {'alpha': 0.5, 'gain': 2.0}), ('clipped_optimal', {'control_weight': 0.01})]),
    ('fridsma_Fr1.2_head', 'fridsma_regular_head', 15.0, (9.0,),
     [('clipped_optimal', {'control_weight': 0.01}), ('hybrid', {'alpha': 0.5, 'gain': 2.0})]),
]


def law_spec(model, law, params):
    if law == 'clipped_optimal':
        return cl.lqr_spec(model, control_weight=params['control_weight'])
    c_max = float(model.sus_c_max.max())
    # 'gain' is given in units of c_max, as bench_control's grid.
    return {'law': law, **{k: (v * c_max if k == 'gain' else v) for k, v in params.items()}}


def label(params):
    return ', '.join(f'{k} {v:g}' + (' c_max' if k == 'gain' else '') for k, v in params.items())


def row(case, name, f, base):
    print(f'| {case} | {name} | {f.accel_rms:.3f} | {100 * (f.accel_rms / base - 1):+.1f} % | '
          f'{f.stroke_max * 1e3:.0f} | {f.end_stop_hits} | {f.damping_mean:.0f} | '
          f'{100 * f.at_max:.0f} % |', flush=True)


def run_case(name, scenario_name, duration, passive_settings, laws, maxiter, screen):
    start = time.perf_counter()
    sc = dataclasses.replace(load_scenario(scenario_name), duration=duration)
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    since = sc.ramp_time + 2.0
    every = sc.control_every
    n_s = model.n_suspensions
    print(f'\n### {name}: scenario {scenario_name}, {duration:g} s, figures from {since:g} s, '
          f'control period {every * sc.internal_dt * 1e3:g} ms\n', flush=True)
    passive = {c: cl.run_passive(model, t, u, ud, damping=np.full(n_s, c), since=since)[0]
               for c in passive_settings}
    best_c = min(passive, key=lambda c: passive[c].accel_rms)
    base = passive[best_c].accel_rms
    hits_allowed = passive[best_c].end_stop_hits
    soft = cl.run_passive(model, t, u, ud, damping=model.sus_c_min.copy(), since=since)[0]
    hard = cl.run_passive(model, t, u, ud, damping=model.sus_c_max.copy(), since=since)[0]
    print(f'passive runs done ({time.perf_counter() - start:.0f} s); building the problem',
          flush=True)
    problem = sab.ScheduleProblem(model, t, u, ud, since, every,
                                  reference_ms=None)
    laws_run = []
    for law, params in laws:
        _, result = cl.run_law(model, law_spec(model, law, params), 'truth', t, u, ud, every,
                               sc.internal_dt, since=since, scenario=sc, seed=sc.seed,
                               output_every=every)
        schedule = sab.schedule_of_run(result, problem.n_blocks, every, every)
        # The law's applied schedule replayed by the core: the law's own run, figure for figure.
        f, _ = sab.resimulate(model, t, u, ud, schedule, every, since)
        laws_run.append((law, params, f, schedule))
        print(f'law {law} ({label(params)}): {f.accel_rms:.3f} m/s^2, hits {f.end_stop_hits} '
              f'({time.perf_counter() - start:.0f} s)', flush=True)
    allowed = [x for x in laws_run if x[2].end_stop_hits <= hits_allowed] or laws_run
    best_law = min(allowed, key=lambda x: x[2].accel_rms)
    starts = {f'passive {best_c:g}': np.full((problem.n_blocks, n_s), best_c),
              'c_min': np.broadcast_to(model.sus_c_min, (problem.n_blocks, n_s)).copy(),
              'c_max': np.broadcast_to(model.sus_c_max, (problem.n_blocks, n_s)).copy(),
              f'law {best_law[0]}': best_law[3]}
    print(f'optimising from {len(starts)} starts (L-BFGS-B, {screen} iterations each, then '
          f'{maxiter} on the best; {problem.n_blocks * n_s} variables)', flush=True)
    bound = sab.semi_active_bound(problem, starts, maxiter=maxiter, screen_maxiter=screen,
                                  hits_allowed=hits_allowed,
                                  progress=lambda s: print(s, flush=True))
    print('\n| case | setting | RMS a_z (m/s^2) | change vs best passive | max stroke (mm) | '
          'end-stop hits | mean c (N s/m) | time at c_max |')
    print('|---|---|---|---|---|---|---|---|')
    for c, f in passive.items():
        row(name, f'passive c {c:g}' + (' (best)' if c == best_c else ''), f, base)
    row(name, f'passive softest c {model.sus_c_min[0]:g}', soft, base)
    row(name, f'passive hardest c {model.sus_c_max[0]:g}', hard, base)
    for law, params, f, _ in laws_run:
        row(name, f'{law} ({label(params)}), truth', f, base)
    row(name, f'**non-causal semi-active bound** (from {bound.start})', bound.figures, base)
    change = 100.0 * (bound.figures.accel_rms / base - 1.0)
    law_change = 100.0 * (best_law[2].accel_rms / base - 1.0)
    beats_laws = all(bound.figures.accel_rms <= f.accel_rms * (1 + 1e-9)
                     for _, _, f, _ in laws_run)
    print(f'\n{name}: bound {bound.figures.accel_rms:.3f} m/s^2 vs best passive {base:.3f} '
          f'({best_c:g} N s/m): {change:+.1f} % (goal -{GOAL:g} %: '
          f'{"reachable in principle" if -change >= GOAL else "out of reach on this record"}'
          f'); best causal law {best_law[0]} {law_change:+.1f} %; bound vs hardest passive '
          f'{100 * (bound.figures.accel_rms / hard.accel_rms - 1):+.1f} %; end-stop hits '
          f'{bound.figures.end_stop_hits} (passive {hits_allowed}); bound <= every law: '
          f'{beats_laws}; optimiser vs core: full-rate RMS {bound.accel_rms:.6f} vs '
          f'{bound.core_accel_rms_full:.6f}, max |a| mismatch {bound.forward_mismatch:.1e} of '
          f'rms; case time {time.perf_counter() - start:.0f} s', flush=True)
    return change


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--screen', type=int, default=20, help='L-BFGS-B iterations per start')
    parser.add_argument('--maxiter', type=int, default=60,
                        help='L-BFGS-B iterations polishing the best start')
    parser.add_argument('--case', choices=[c[0] for c in CASES], action='append',
                        help='run only these cases')
    args = parser.parse_args(argv)
    start = time.perf_counter()
    for case in CASES:
        if args.case and case[0] not in args.case:
            continue
        run_case(*case, maxiter=args.maxiter, screen=args.screen)
    print(f'\nbench_semi_active_bound: {time.perf_counter() - start:.0f} s')


if __name__ == '__main__':
    sys.exit(main())
