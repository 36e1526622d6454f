"""Records of a paper's number beside ours, and how they are written out.

Every row says what it is: ``fitted`` (a coefficient was calibrated on it, so agreement is by
construction), ``predicted`` (computed with nothing tuned on it), ``check`` (a consistency
check of the paper against its own stated parameters) or ``derived`` (a quantity the paper
does not report, shown for context).
"""
import csv
import dataclasses
import math
from pathlib import Path

STATUSES = ('fitted', 'predicted', 'check', 'derived')


@dataclasses.dataclass
class Comparison:
    table: str                  # where in the paper: 'Table 7', 'Fig. 12', 'section 4.1'
    case: str                   # the set-up: 'H/b 0.111, lambda/L 2'
    quantity: str               # 'cabin heave amplitude'
    unit: str
    paper: float | None         # None where the paper gives no number
    ours: float
    status: str
    note: str = ''

    def __post_init__(self):
        if self.status not in STATUSES:
            raise ValueError(f'comparison status {self.status!r}: allowed {STATUSES}')

    @property
    def relative_difference(self):
        """(ours - paper) / |paper|, or None where the paper gives no (or a zero) number."""
        if self.paper is None or self.paper == 0 or not math.isfinite(self.paper):
            return None
        return (self.ours - self.paper) / abs(self.paper)


@dataclasses.dataclass
class Goal:
    """One of the issue's pass/fail goals, measured."""
    name: str
    passed: bool
    detail: str


@dataclasses.dataclass
class PaperResult:
    paper: str                  # seed file name, e.g. '001_db0d17d84c1baa18.txt'
    title: str
    comparisons: list
    goals: list = dataclasses.field(default_factory=list)
    figures: list = dataclasses.field(default_factory=list)    # PNG paths
    notes: str = ''             # Markdown: method, what was fitted, why a number cannot follow


def _number(value, digits=4):
    if value is None:
        return '-'
    if value == 0 or 1e-3 <= abs(value) < 1e5:
        return f'{value:.{digits}g}'
    return f'{value:.3e}'


def markdown_table(comparisons):
    lines = ['| table | case | quantity | unit | paper | ours | diff | status | note |',
             '|---|---|---|---|---|---|---|---|---|']
    for c in comparisons:
        diff = c.relative_difference
        lines.append(f'| {c.table} | {c.case} | {c.quantity} | {c.unit} | {_number(c.paper)} '
                     f'| {_number(c.ours)} | {"-" if diff is None else f"{100 * diff:+.1f} %"} '
                     f'| {c.status} | {c.note} |')
    return '\n'.join(lines)


def markdown_goals(goals):
    lines = ['| goal | met | measured |', '|---|---|---|']
    lines += [f'| {g.name} | {"yes" if g.passed else "no"} | {g.detail} |' for g in goals]
    return '\n'.join(lines)


def write_result(result, out_dir):
    """Writes ``comparisons.csv`` and ``report.md`` of one paper into out_dir; returns the .md."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / 'comparisons.csv', 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(['table', 'case', 'quantity', 'unit', 'paper', 'ours',
                         'relative_difference', 'status', 'note'])
        for c in result.comparisons:
            writer.writerow([c.table, c.case, c.quantity, c.unit,
                             '' if c.paper is None else repr(c.paper), repr(c.ours),
                             '' if c.relative_difference is None else
                             repr(c.relative_difference), c.status, c.note])
    parts = [f'# {result.title}', '', f'Source: `{result.paper}`', '']
    if result.goals:
        parts += ['## Goals', '', markdown_goals(result.goals), '']
    parts += ['## Paper against ours', '', markdown_table(result.comparisons), '']
    if result.notes:
        parts += ['## Method and checks', '', result.notes.strip(), '']
    if result.figures:
        parts += ['## Figures', '']
        for figure in map(Path, result.figures):
            shown = figure.relative_to(out_dir) if figure.is_relative_to(out_dir) else figure
            parts.append(f'![{figure.stem}]({shown})')
        parts.append('')
    path = out_dir / 'report.md'
    path.write_text('\n'.join(parts))
    return path
