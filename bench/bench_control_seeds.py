"""Do the damper-law comparison's winners hold on seas they were not tuned on? (a bench)

    PYTHONPATH=. python bench/bench_control_seeds.py [--seeds 8] [--first-seed N]
        [--tune-seeds K] [--guard [--guard-engage E] | --tune-guard] [--estimate] [--quick]
        [--case NAME] [--out DIR]

bench_control.py picks each law's gains, and the best passive setting, on one seeded sea (the
scenario's own seed) and reports the cut on that same sea: an in-sample figure of one short
record. Here the same search is run on that tuning seed, and then the tuned passive setting
and every law at its tuned gains are run again on ``--seeds`` other realisations of the same
sea state (seeds ``seed + 1 .. seed + M``, or from ``--first-seed``: same spectrum, new
phases), from the true state.
The comparison is paired (common random numbers: every setting sees the same M seas), so the
per-seed cut ``1 - a_law / a_passive`` has a much smaller spread than either RMS; its mean is
given with a Student-t 95 % interval over the M seeds (scipy.stats.t). The issue's goal, a cut
of 30 % or more with no more end-stop hits than the best passive setting, is checked per seed.
Also given: the cut against the best passive setting of each seed in hindsight (the passive
setting tuned on that very sea, the harder comparison).

``--guard`` adds each law at its tuned gains inside the end-stop guard (damper_laws.
EndStopGuard at its defaults, chosen beforehand and not tuned: the command ramps to c_max over
the last 30 % of the way to a stop, on the stroke predicted 20 ms ahead). ``--estimate`` also
runs each case's best law (by the tuning seed, from the true state, among those with no more
end-stop hits there than the passive setting) from the state filter the state_estimator node
runs, on the same M seeds (its IMU draws follow the seed). Only the random seas are run: a
regular sea or the 0.8 Hz impact input is the same sea for every seed. ``--out``: a PNG per
case of the per-seed cuts.

``--tune-seeds K`` tunes on K seeds (the scenario's and the K - 1 after it) instead of one:
each setting's RMS pooled over them (root of the mean square), its end-stop hits summed, and
the hits rule on the sums, so that the choice does not rest on where one record's slams fell.
``--tune-guard`` adds each law inside the end-stop guard with the guard tuned too: every gain
setting of the law times every guard in GUARDS (the ramp at four engage fractions, the arrest
rule at three effective masses). The law marked "the pick" is the lowest on the tuning seeds
among all those within the hits rule: the protocol's answer, to be read on the other seeds.
"""
import argparse
import math
import os
import sys
import time

import numpy as np
from scipy import stats

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_control as bc  # noqa: E402  (the tuning grid and search are bench_control's)

from sealab_ros.core import closed_loop as cl  # noqa: E402
from sealab_ros.core.errors import InputError  # noqa: E402

#: Sea types whose realisation does not depend on the seed.
DETERMINISTIC_SEAS = ('regular', 'impact')
GOAL_CUT = 0.30
CONFIDENCE = 0.95


GUARD = ' + end-stop guard'
#: The end-stop guards --tune-guard searches (with each law's gain settings): the ramp at
#: these engage fractions, and the arrest rule at these effective masses (kg).
GUARD_ENGAGES = (0.8, 0.9, 0.95, 0.98)
GUARD_ARREST_MASSES = (10.0, 30.0, 100.0)
GUARDS = ([{'engage': e} for e in GUARD_ENGAGES]
          + [{'arrest_mass': m} for m in GUARD_ARREST_MASSES])


def tune(sc, passive_settings, quick, guard=None, tune_seeds=1, guards=None):
    """On the tuning seeds (``sc``'s seed and the ``tune_seeds - 1`` after it): (model, best
    passive c, {label: (figures, params, spec)}, passive figures), each law's gains as
    bench_control's search finds them (lowest pooled RMS a_z among the settings with no more
    end-stop hits, summed over the tuning seeds, than the best passive setting). With ``guard``
    (an ``end_stop_guard`` spec value) each law also inside EndStopGuard at the same gains;
    with ``guards`` (such values) the guarded law is searched instead over its gain settings
    times these guards (label ``law + end-stop guard`` either way)."""
    model = sc.model()
    seas = bc.seas_of(sc, model, range(sc.seed, sc.seed + tune_seeds))
    runs = [bc.passive_runs(model, t, u, ud, passive_settings, s.ramp_time + 2.0)
            for s, t, u, ud in seas]
    passive = {c: bc.pooled([r[c] for r in runs]) for c in passive_settings}
    best_c = min(passive, key=lambda c: passive[c].accel_rms)
    hits = passive[best_c].end_stop_hits
    laws = {}
    for law, settings in bc.grid(model).items():
        settings = settings[:1] if quick else settings
        laws[law] = bc.search(model, [(p, bc.spec_of(model, law, p)) for p in settings], seas,
                              hits)
        f, params, spec = laws[law]
        if guards:
            laws[law + GUARD] = bc.search(
                model, [({**p, **g}, {**bc.spec_of(model, law, p), 'end_stop_guard': g})
                        for p in settings for g in guards], seas, hits)
        elif guard is not None:
            guarded = {**spec, 'end_stop_guard': guard}
            laws[law + GUARD] = (bc.run_on(model, guarded, seas), params, guarded)
        line = f'  tuned {law}: {bc.label(params)} {f.accel_rms:.3f} m/s^2 ({f.end_stop_hits} ' \
            f'hits; passive {hits})'
        if law + GUARD in laws:
            fg, pg, _ = laws[law + GUARD]
            line += f'; guarded {bc.label(pg)} {fg.accel_rms:.3f} ({fg.end_stop_hits} hits)'
        print(line, flush=True)
    return model, best_c, laws, passive


def seed_range(seeds):
    """' 3' or 's 3-5' (after 'seed') for a range of seeds."""
    return f' {seeds.start}' if len(seeds) == 1 else f's {seeds.start}-{seeds.stop - 1}'


def mean_interval(values):
    """(mean, half-width of its two-sided CONFIDENCE Student-t interval) of a sample."""
    values = np.asarray(values, float)
    if len(values) < 2:
        return float(values.mean()), math.nan
    mean, sem = float(values.mean()), float(stats.sem(values))
    if sem == 0.0:
        return mean, 0.0
    low, high = stats.t.interval(CONFIDENCE, len(values) - 1, loc=mean, scale=sem)
    return mean, float(high - low) / 2.0


def run_seeds(sc, model, best_c, laws, passive_settings, seeds, estimate_law=None):
    """Per seed: passive figures of every setting, each law's figures at its tuned gains (from
    the truth) and, for ``estimate_law``, from the estimate. Prints a line per seed."""
    rows = []
    for k, (s, t, u, ud) in enumerate(bc.seas_of(sc, model, seeds)):
        start = time.perf_counter()
        seed = s.seed
        since = s.ramp_time + 2.0
        passive = bc.passive_runs(model, t, u, ud, passive_settings, since)
        truth = {}
        for law, (_, _, spec) in laws.items():
            truth[law], _ = cl.run_law(model, spec, 'truth', t, u, ud, s.control_every,
                                       s.internal_dt, since=since, scenario=s, seed=seed)
        estimated = None
        if estimate_law is not None:
            try:
                estimated, _ = cl.run_law(model, laws[estimate_law][2],
                                          'estimate', t, u, ud, s.control_every,
                                          s.internal_dt, since=since, scenario=s, seed=seed)
            except InputError as refused:
                print(f'  seed {seed}: {estimate_law} not run from the estimate: {refused}')
        rows.append((seed, passive, truth, estimated))
        best = min(truth, key=lambda law: truth[law].accel_rms)
        print(f'  seed {seed} ({k + 1}/{len(seeds)}, {time.perf_counter() - start:.0f} s): '
              f'passive {best_c:g} {passive[best_c].accel_rms:.3f} m/s^2 '
              f'({passive[best_c].end_stop_hits} hits), lowest law {best} '
              f'{truth[best].accel_rms:.3f} ({truth[best].end_stop_hits} hits)', flush=True)
    return rows


def summarise(name, best_c, laws, tuning_passive, rows, estimate_law, pick=None):
    """Print the table (``pick``, the law chosen on the tuning seeds, marked); return {law:
    per-seed cuts} for the plot."""
    base_tuning = tuning_passive[best_c]
    cuts = {}
    print(f'\n### {name}: {len(rows)} seeds besides the tuning seeds; passive {best_c:g} N s/m '
          f'(best on the tuning seeds); cut = 1 - RMS a_z(law) / RMS a_z(passive), per seed\n')
    print('| law | gains | tuning seeds cut | mean cut (95 % interval) | min / max | seeds at '
          '>= 30 % | seeds with more hits than passive | hits law / passive | mean cut vs '
          'hindsight-best passive, hits law / it |')
    print('|---|---|---|---|---|---|---|---|---|')

    def line(label, gains, in_sample, figs):
        base = [r[1][best_c] for r in rows]
        cut = np.array([1.0 - f.accel_rms / b.accel_rms for f, b in zip(figs, base)])
        best = [min(r[1].values(), key=lambda p: p.accel_rms) for r in rows]
        hindsight = np.array([1.0 - f.accel_rms / p.accel_rms for f, p in zip(figs, best)])
        more_hits = sum(f.end_stop_hits > b.end_stop_hits for f, b in zip(figs, base))
        goal = sum((c >= GOAL_CUT) and (f.end_stop_hits <= b.end_stop_hits)
                   for c, f, b in zip(cut, figs, base))
        mean, half = mean_interval(cut)
        hmean, hhalf = mean_interval(hindsight)
        tuned = '-' if math.isnan(in_sample) else f'{100 * in_sample:+.1f} %'
        print(f'| {label} | {gains} | {tuned} | {100 * mean:+.1f} % '
              f'(+- {100 * half:.1f}) | {100 * cut.min():+.1f} / {100 * cut.max():+.1f} % | '
              f'{goal} of {len(rows)} | {more_hits} | '
              f'{sum(f.end_stop_hits for f in figs)} / {sum(b.end_stop_hits for b in base)} | '
              f'{100 * hmean:+.1f} % (+- {100 * hhalf:.1f}), hits '
              f'{sum(f.end_stop_hits for f in figs)} / {sum(p.end_stop_hits for p in best)} |',
              flush=True)
        return cut

    for law, (f_tuned, params, _) in laws.items():
        in_sample = 1.0 - f_tuned.accel_rms / base_tuning.accel_rms
        cuts[law] = line(f'**{law}** (the pick)' if law == pick else law, bc.label(params),
                         in_sample, [r[2][law] for r in rows])
    if estimate_law is not None and all(r[3] is not None for r in rows):
        cuts[f'{estimate_law} (estimate)'] = line(
            f'{estimate_law}, from the estimate', bc.label(laws[estimate_law][1]), math.nan,
            [r[3] for r in rows])
    return cuts


def plot(name, cuts, out):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 4.5))
    labels = list(cuts)
    for i, law in enumerate(labels):
        values = 100 * cuts[law]
        ax.plot(np.full(len(values), i), values, 'o', alpha=0.6)
        mean, half = mean_interval(values)
        ax.errorbar(i + 0.2, mean, yerr=half, fmt='k_', capsize=4)
    ax.axhline(100 * GOAL_CUT, color='r', ls='--', lw=1, label='goal 30 %')
    ax.axhline(0.0, color='grey', lw=0.8)
    ax.set_xticks(range(len(labels)), labels, rotation=30, ha='right', fontsize=8)
    ax.set_ylabel('cut of RMS a_z vs tuned passive (%)')
    ax.set_title(f'{name}: per-seed cuts (dots) and mean with 95 % interval (bars)')
    ax.legend(loc='best', fontsize=8)
    fig.tight_layout()
    path = os.path.join(out, f'control_seeds_{name}.png')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=8, help='seas besides the tuning seeds')
    parser.add_argument('--first-seed', type=int, default=None,
                        help='first of those seeds (default: the one after the tuning '
                        'seeds); a fresh range checks a choice made on another')
    parser.add_argument('--guard', action='store_true',
                        help='also each law inside the end-stop guard (EndStopGuard defaults)')
    parser.add_argument('--guard-engage', type=float, default=None,
                        help='with --guard: its engage fraction instead of the default')
    parser.add_argument('--tune-guard', action='store_true',
                        help='each law inside the end-stop guard as well, its gains and the '
                        f'guard (engage {", ".join(map(str, GUARD_ENGAGES))}; arrest mass '
                        f'{", ".join(map(str, GUARD_ARREST_MASSES))} kg) tuned together')
    parser.add_argument('--tune-seeds', type=int, default=1,
                        help='tune on this many seeds (the scenario\'s and those after it), '
                        'pooled: RMS over all, end-stop hits summed')
    parser.add_argument('--estimate', action='store_true',
                        help="also run each case's best law from the state filter's estimate")
    parser.add_argument('--quick', action='store_true', help='first gain of each law only')
    parser.add_argument('--case', action='append', choices=[c[0] for c in bc.CASES],
                        help='run only these cases')
    parser.add_argument('--out', default=None, help='folder for the PNGs')
    args = parser.parse_args(argv)
    if args.seeds < 2:
        parser.error(f'--seeds {args.seeds}: must be at least 2 (an interval needs two)')
    if args.tune_seeds < 1:
        parser.error(f'--tune-seeds {args.tune_seeds}: must be at least 1')
    if args.tune_guard and args.guard_engage is not None:
        parser.error('--guard-engage: not with --tune-guard, which tunes the guard')
    start = time.perf_counter()
    for name, scenario_name, duration, _, passive_settings, sea in bc.CASES:
        if args.case and name not in args.case:
            continue
        sc = bc.case_scenario(scenario_name, duration, sea)
        if sc.sea.get('type') in DETERMINISTIC_SEAS:
            print(f'\n{name}: skipped (its {sc.sea["type"]} sea is the same for every seed)')
            continue
        tuning = range(sc.seed, sc.seed + args.tune_seeds)
        first = tuning.stop if args.first_seed is None else args.first_seed
        seeds = range(first, first + args.seeds)
        if set(seeds) & set(tuning):
            parser.error(f'--first-seed {first}: the seeds {seeds.start}-{seeds.stop - 1} '
                         f'must leave out the tuning seed{seed_range(tuning)}')
        print(f'\n{name}: tuning on seed{seed_range(tuning)} ...', flush=True)
        guard = None
        if args.guard:
            guard = True if args.guard_engage is None else {'engage': args.guard_engage}
        model, best_c, laws, passive = tune(sc, passive_settings, args.quick, guard,
                                            args.tune_seeds,
                                            GUARDS if args.tune_guard else None)
        best_law = bc.lowest_within_hits([(v[0], law) for law, v in laws.items()],
                                         passive[best_c].end_stop_hits)[1]
        print(f'  the pick (lowest on the tuning seeds within the hits rule): {best_law}, '
              f'{bc.label(laws[best_law][1])}', flush=True)
        rows = run_seeds(sc, model, best_c, laws, passive_settings, seeds,
                         best_law if args.estimate else None)
        cuts = summarise(name, best_c, laws, passive, rows, best_law if args.estimate
                         else None, pick=best_law)
        if args.out:
            os.makedirs(args.out, exist_ok=True)
            print(f'\nwrote {plot(name, cuts, args.out)}')
    print(f'\nbench_control_seeds: {time.perf_counter() - start:.0f} s')


if __name__ == '__main__':
    sys.exit(main())
