"""The ``sealab`` command.

    sealab run SCENARIO [--out DIR] [--namespace NS] [--time-mode M] [--duration S]
                                                          the node graph, recorded to MCAP
    sealab report BAG [BAG ...] [--baseline BAG] [--out DIR]
                                                          seakeeping report with plots
    sealab simulate SCENARIO [--out DIR] [--duration S]   offline run, summary, PNG, JSON
    sealab vessel NAME[:VARIANT]                          dofs, static loads, modes
    sealab sweep SWEEP.yaml [--out DIR] [--scheduler ADDR] parameter sweeps, Monte Carlo seas,
                                                          optimisation (local or Dask)
    sealab measured-in SCENARIO [--bag BAG] [--reference R] pontoon IMUs -> displacement ->
                                                          driven pontoons -> platform vs truth
    sealab fidelity [PAPER ...] [--out DIR] [--quick]     the three papers' tables beside ours
"""
import argparse
import json
import os
import sys

import numpy as np

from sealab_ros.cli_options import check_duration, output_folder
from sealab_ros.core.errors import InputError
from sealab_ros.sweep_cli import add_sweep_parser
from sealab_ros.fidelity.runner import add_parser as add_fidelity_parser


def _simulate(args):
    from sealab_ros.core.run_summary import format_summary, plot_time_histories, summarise
    from sealab_ros.core.scenario import load_scenario, sea_record
    from sealab_ros.core.simulate import simulate
    import dataclasses
    scenario = load_scenario(args.scenario)
    model = scenario.model()
    out = output_folder(args.out or os.path.join('runs', scenario.name))
    if args.duration is not None and args.duration < 2 * scenario.internal_dt:
        raise InputError('--duration', 'seconds', args.duration,
                         f'must span at least two internal steps ({2 * scenario.internal_dt:g} '
                         f's at the scenario\'s internal_dt {scenario.internal_dt:g} s)')
    longer = args.duration and float(args.duration) > scenario.duration + 1e-9
    if longer:
        # A longer sea of the same spectrum and seed. A random sea's realisation depends on its
        # length (its FFT grid), so it is not the graph's.
        scenario = dataclasses.replace(scenario, duration=float(args.duration))
        print(f'[sealab] --duration {scenario.duration:g} s is longer than the scenario file\'s: '
              f'its sea is synthesised anew for that length (sealab run refuses it)')
    t, u, ud, _ = sea_record(scenario, model)
    if args.duration and not longer:
        # The scenario's own sea, cut where the run ends: the sea the graph's wave generator
        # publishes for `sealab run --duration` (a sea drawn for the shorter length would be
        # another realisation).
        keep = int(round(float(args.duration) / scenario.internal_dt)) + 1
        t, u, ud = t[:keep], u[:keep], ud[:keep]
        scenario = dataclasses.replace(scenario, duration=float(args.duration))
    print(f'[sealab] {scenario.name}: {model.name} for {scenario.duration:g} s at '
          f'{1 / scenario.internal_dt:g} Hz internal step', flush=True)
    from sealab_ros.core.integrators import step_size_warnings
    for warning in step_size_warnings(model, scenario.internal_dt):
        print(f'[sealab] warning: {warning}', file=sys.stderr, flush=True)
    damping = controller = None
    law = scenario.control.get('law', 'passive')
    if law == 'passive' and set(scenario.control) <= {'law', 'c'}:
        if 'c' in scenario.control:    # (checked by scenario.model(): in the damper's range)
            damping = np.broadcast_to(scenario.damper_law(model).c, (model.n_suspensions,))
    else:
        # As the graph runs it by default: the law from the state filter's estimate, through
        # the dampers' lag (core/closed_loop.py).
        from sealab_ros.core.closed_loop import Controller
        print(f'[sealab] law {law} from the state estimate, closed loop in the core',
              flush=True)
        controller = Controller(model, dict(scenario.control), 'estimate', t, u, ud,
                                scenario.control_every, scenario.internal_dt,
                                scenario=scenario, seed=scenario.seed)
    every = int(round(1.0 / (scenario.output_rate * scenario.internal_dt)))
    result = simulate(model, t, u, ud, dt=scenario.internal_dt, damping=damping,
                      controller=controller, output_every=every,
                      **({'control_every': scenario.control_every} if controller else {}))
    summary = summarise(result, scenario)
    summary['real_time_factor'] = summary['simulated_s'] / max(summary['wall_s'], 1e-9)
    print(format_summary(summary, scenario))
    print(f'  real-time factor {summary["real_time_factor"]:.0f}x')
    png = plot_time_histories(result, os.path.join(out, 'time_histories.png'),
                              title=f'{scenario.name}: {model.name}')
    with open(os.path.join(out, 'summary.json'), 'w') as handle:
        json.dump(summary, handle, indent=2, default=float)
    print(f'[sealab] wrote {png} and {os.path.join(out, "summary.json")}')
    return 0


def _run(args):
    """The node graph of a scenario as separate processes, recorded to MCAP, then its summary."""
    from sealab_ros.graph import graph_env, graph_nodes, normalise_namespace
    from sealab_ros.launcher import launch_graph
    out = output_folder(args.out or os.path.join('runs', os.path.splitext(os.path.basename(
        args.scenario))[0]))
    bag = None if args.no_record else os.path.join(out, 'run.mcap')
    if bag and os.path.exists(bag):
        raise InputError(bag, 'output', bag, 'exists; refusing to overwrite (use --out)')
    scenario, model, specs = graph_nodes(args.scenario, namespace=args.namespace,
                                         time_mode=args.time_mode, duration=args.duration,
                                         bag=bag, respawn=args.keep_going)
    ns = normalise_namespace(scenario.namespace if args.namespace is None else args.namespace)
    print(f'[sealab] {scenario.name}: {len(specs)} nodes, mode '
          f'{args.time_mode or scenario.time_mode}, namespace {ns or "/"}'
          + (f', recording {bag}' if bag else ''), flush=True)
    code = launch_graph(specs, env=graph_env())
    if code != 0:
        print(f'[sealab] graph ended with exit code {code}', file=sys.stderr)
        return code
    if bag:
        from sealab_ros.bag.reader import open_bag
        from sealab_ros.core.bag_summary import summarise_bag
        from sealab_ros import report
        # The console summary and the report leave out the same start: the ramp, at most a
        # quarter of the run.
        run_length = args.duration or scenario.duration
        skip = min(scenario.ramp_time, 0.25 * run_length)
        summary = summarise_bag(open_bag(bag), model.spec.cabin, ns, skip_s=skip)
        print(f'[sealab] bag {bag}: {sum(summary["messages"].values())} messages on '
              f'{len(summary["messages"])} topics, {summary["simulated_s"]:.1f} s simulated')
        print(f'  RMS cabin vertical acceleration {summary["rms_vertical_accel_g"]:.4f} g '
              f'(peak {summary["peak_vertical_accel_g"]:.4f} g), RMS roll '
              f'{summary["rms_roll_deg"]:.3f} deg, RMS pitch {summary["rms_pitch_deg"]:.3f} deg')
        for name, rms, peak in zip(model.suspension_names, summary.get('stroke_rms_m', []),
                                   summary.get('stroke_max_abs_m', [])):
            print(f'  stroke {name}: RMS {rms * 1000:.2f} mm, max {peak * 1000:.2f} mm')
        with open(os.path.join(out, 'bag_summary.json'), 'w') as handle:
            json.dump(summary, handle, indent=2, default=float)
        # The full seakeeping report (tables and plots) from the bag.
        report_args = [bag, '--out', os.path.join(out, 'report'), '--force', '--skip',
                       f'{skip:g}']
        if ns or scenario.measured_in:   # a measured-in bag also holds the truth graph
            report_args += ['--namespace', ns or '/']
        return report.main(report_args)
    return 0


def _report(args):
    from sealab_ros import report
    return report.main(args.report_args)


def _vessel(args):
    from sealab_ros.core.linear_analysis import modes
    from sealab_ros.core.model import build_model
    model = build_model(args.vessel)
    info = model.summary()
    print(f'{info["vessel"]}: dofs {", ".join(info["dofs"])}; inputs {len(info["inputs"])}')
    for name, d in info['static_deflection_m'].items():
        print(f'  static deflection {name}: {d * 1000:.1f} mm')
    for name, p in info['static_contact_load_N'].items():
        print(f'  static contact load {name}: {p:.1f} N')
    for mode in modes(model):
        if abs(mode.eigenvalue.imag) > 0.0 or mode.eigenvalue.real == 0.0:
            print(f'  mode {mode.dominant_dof:<20} f_n {mode.natural_frequency_hz:7.3f} Hz  '
                  f'zeta {mode.damping_ratio:6.3f}')
        else:   # one root of an overdamped pair (or a lone decay): no frequency, a time constant
            print(f'  mode {mode.dominant_dof:<20} real root, time constant '
                  f'{-1.0 / mode.eigenvalue.real:7.3f} s (overdamped)')
    return 0


def _measured_in(args):
    """Paper 002, 3.2.3 offline: reconstructed pontoon motion in, platform motion out."""
    import dataclasses
    from sealab_ros.core import measured_in
    from sealab_ros.core.scenario import load_scenario
    scenario = load_scenario(args.scenario)
    if args.duration:
        scenario = dataclasses.replace(scenario, duration=float(args.duration))
    bag = None
    if args.bag:
        from sealab_ros.bag.reader import open_bag
        bag = open_bag(args.bag)
    namespace = '/' + args.namespace.strip('/') if args.namespace.strip('/') else ''
    report = measured_in.validate(scenario, source=args.source, preset=args.preset,
                                  reference=args.reference, edge_s=args.edge, bag=bag,
                                  namespace=namespace)
    print('\n'.join(measured_in.format_report(report)))
    if args.json:
        figures = {'displacement': report.displacement, 'platform': report.platform,
                   'platform_true_in': report.platform_true_in}
        with open(args.json, 'w') as handle:
            json.dump({k: {name: dataclasses.asdict(s) for name, s in v.items()}
                       for k, v in figures.items()} | {
                'source': report.source, 'reference': report.reference,
                'edge_s': report.edge_s, 'preset': report.preset}, handle, indent=2)
        print(f'[sealab] wrote {args.json}')
    return 0


def _dds_env(args):
    """Print, as shell lines, what sealab run gives its nodes (graph_env) where this
    environment differs: for ``ros2 run`` in a shell of one's own."""
    import shlex
    from sealab_ros.graph import graph_env_changes
    changed, dropped = graph_env_changes()
    for name, value in sorted(changed.items()):
        print(f'export {name}={shlex.quote(value)}')
    for name in dropped:
        print(f'unset {name}')
    return 0


def main(argv=None):
    parser = argparse.ArgumentParser(prog='sealab', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest='verb', required=True)
    p = sub.add_parser('simulate', help='offline run of a scenario (no ROS needed)')
    p.add_argument('scenario', help='scenario name in config/scenarios or a YAML path')
    p.add_argument('--out', help='output folder (default runs/<scenario>)')
    p.add_argument('--duration', type=float,
                   help="run only the first S seconds of the scenario's sea, as sealab run "
                        '--duration does (longer than the scenario: a new, longer sea)')
    p.set_defaults(func=_simulate)
    p = sub.add_parser('run', help='run the node graph of a scenario, recorded to MCAP')
    p.add_argument('scenario', help='scenario name in config/scenarios or a YAML path')
    p.add_argument('--out', help='output folder (default runs/<scenario>)')
    p.add_argument('--namespace', help='ROS namespace (default: the scenario\'s)')
    p.add_argument('--time-mode', choices=('lockstep', 'sim', 'real'))
    p.add_argument('--duration', type=float, help='override the run length (s)')
    p.add_argument('--no-record', action='store_true', help='do not record a bag')
    p.add_argument('--keep-going', action='store_true',
                   help='start the IMUs, the estimator and the controller again when one dies, '
                        'instead of ending the run')
    p.set_defaults(func=_run)
    p = sub.add_parser('report', help='seakeeping report (Markdown/HTML + PNG) from bags',
                       add_help=False)
    p.add_argument('report_args', nargs=argparse.REMAINDER,
                   help='BAG [BAG ...] [--baseline BAG] [--out DIR] ... (sealab report --help)')
    p.set_defaults(func=_report)
    p = sub.add_parser('vessel', help='show a vessel: dofs, static loads, modes')
    p.add_argument('vessel', help='NAME or NAME:VARIANT or a YAML path')
    p.set_defaults(func=_vessel)
    p = sub.add_parser('measured-in', help='pontoon IMUs -> displacement -> driven pontoons -> '
                       'platform against the truth (paper 002, 3.2.3), offline')
    p.add_argument('scenario', help='truth scenario (free pontoons, or an impact sea)')
    p.add_argument('--source', choices=('impact', 'simulate', 'bag'),
                   help='truth: prescribed impact, core run, or --bag (default: picked)')
    p.add_argument('--bag', help='MCAP of a graph run of SCENARIO: its imu/<mount> records')
    p.add_argument('--namespace', default='', help='namespace of that run in the bag')
    p.add_argument('--preset', choices=('ideal', 'mems_16g', 'tactical'),
                   help="IMU error model (default: the scenario's; a bag keeps its own)")
    p.add_argument('--reference', choices=('mean', 'start'), default='mean',
                   help="displacement constant: record mean, or the paper's 0 at the start")
    p.add_argument('--edge', type=float, default=10.0,
                   help='seconds left out at each end of the comparison (default 10)')
    p.add_argument('--duration', type=float,
                   help='override the scenario duration (s)')
    p.add_argument('--json', help='also write the figures to this JSON file')
    p.set_defaults(func=_measured_in)
    p = sub.add_parser('dds-env', help='print the DDS settings sealab run gives its nodes, as '
                       'shell lines (eval "$(sealab dds-env)" before ros2 run or ros2 launch)')
    p.set_defaults(func=_dds_env)
    add_sweep_parser(sub)
    add_fidelity_parser(sub)
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ['report']:
        from sealab_ros import report
        return report.main(argv[1:])
    args = parser.parse_args(argv)
    try:
        check_duration(getattr(args, 'duration', None))
        return args.func(args)
    except InputError as error:
        print(f'sealab: error: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
