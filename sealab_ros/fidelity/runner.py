"""``sealab fidelity``: run the papers' set-ups and print their numbers beside ours."""
import argparse
import importlib
import sys
import time
from pathlib import Path

from sealab_ros.core.errors import InputError
from sealab_ros.fidelity.comparison import markdown_goals, markdown_table, write_result

# seed file prefix -> module of sealab_ros.fidelity
PAPERS = {'000': 'sealab', '001': 'fridsma', '002': 'rescue'}


def run_papers(papers, out_dir, quick=False, stream=sys.stdout):
    """Runs each paper's module into out_dir/<module>; returns {prefix: PaperResult}."""
    results = {}
    for prefix in papers:
        module = importlib.import_module(f'sealab_ros.fidelity.{PAPERS[prefix]}')
        started = time.monotonic()
        print(f'[fidelity] paper {prefix} ({PAPERS[prefix]}) ...', file=stream, flush=True)
        result = module.run(Path(out_dir) / PAPERS[prefix], quick=quick)
        path = write_result(result, Path(out_dir) / PAPERS[prefix])
        print(f'[fidelity] paper {prefix}: {len(result.comparisons)} rows, '
              f'{sum(g.passed for g in result.goals)}/{len(result.goals)} goals met, '
              f'{time.monotonic() - started:.1f} s -> {path}', file=stream, flush=True)
        results[prefix] = result
    return results


def add_parser(sub):
    p = sub.add_parser('fidelity', help="the papers' tables reproduced beside ours (issue 7)")
    p.add_argument('papers', nargs='*', default=[], metavar='PAPER',
                   help=f'paper prefixes {", ".join(PAPERS)} (default: all)')
    p.add_argument('--out', default='runs/fidelity', help='output folder (default %(default)s)')
    p.add_argument('--quick', action='store_true',
                   help='coarser grids and shorter runs (what the tests use)')
    p.set_defaults(func=_main)


def _main(args):
    papers = args.papers or sorted(PAPERS)
    unknown = [p for p in papers if p not in PAPERS]
    if unknown:
        raise InputError('sealab fidelity', 'paper', unknown[0],
                         f'allowed: {", ".join(PAPERS)} (seed file prefixes)')
    results = run_papers(papers, args.out, quick=args.quick)
    for prefix, result in results.items():
        print(f'\n## {result.title}\n')
        if result.goals:
            print(markdown_goals(result.goals) + '\n')
        print(markdown_table(result.comparisons))
    return 0


def main(argv=None):
    parser = argparse.ArgumentParser(prog='sealab')
    add_parser(parser.add_subparsers(dest='verb', required=True))
    args = parser.parse_args(['fidelity', *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)
