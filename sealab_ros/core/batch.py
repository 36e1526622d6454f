"""Batch engine: parameter sweeps over seeded sea realisations, with the physics of the graph.

A sweep file (``config/sweeps/*.yaml``) names a base scenario (and optionally another vessel,
run length and steps), a grid of parameters and the number of seeded realisations per grid
point. Realisation ``i`` of every point uses the sea seed ``seed + i`` (common random numbers:
points differ by their parameters only, not by their luck).

Sweep parameters (all optional; the grid is their Cartesian product, in file order):

=========================  =====  ==============================================================
``suspension_stiffness``   N/m    stiffness of the suspensions (all, or ``suspensions:``)
``suspension_damping``     N s/m  nominal (passive) damping of the same suspensions
``damping_ratio``          -      damping ``c = 2 zeta sqrt(k m)`` at the point's stiffness
                                  (paper 002, eq. (2)); ``m`` is ``damping_ratio_mass`` (kg,
                                  default the cabin mass per suspension)
``speed``                  m/s    the vessel's constant forward speed
``heading_deg``            deg    mean wave heading (180 = head seas)
``hs``, ``tp``             m, s   significant height and peak period of the scenario's sea
``control.<gain>``         -      a parameter of the damper law (the scenario's, or the sweep
                                  file's ``control:`` mapping; e.g.
                                  ``control.c_sky``); the run is then closed loop
=========================  =====  ==============================================================

``control.end_stop_guard.engage`` (``.arrest_mass``, ``.lookahead``) sweeps a parameter of the
end-stop guard around the law (damper_laws.EndStopGuard); the guard is on at every point of
such an axis.

Values are a list (``[3000, 4500]``) or ``{start, stop, num}`` (``num`` evenly spaced values,
``scale: log`` for geometric spacing).

Runs: for a linear run (random sea, passive nominal damping, exact integrator) the realisations
of a task are integrated together with the integrator's own FOH discretisation (see
:func:`simulate_realisations`): either the modal recursion (``scipy.signal.lfilter`` along time,
realisations as rows, cache-sized time blocks) over their full-rate input records, or its
closed-form solution (the discrete steady state at each sea component plus the modal transient
after the start-up ramp), formed only at the output samples. The sea is the scenario's
(``sea_record``'s arithmetic, one spectrum quadrature for all seeds). Each realisation is checked
as ``simulate`` checks its modal pass (no lift-off, no end stop at any internal step); one that
fails, and every nonlinear run (closed-loop laws, constant non-nominal damping, regular or
impact seas), goes through ``simulate`` itself. Metrics are the run summary's
(:func:`run_summary.summarise`, what the bag report prints), flattened to table columns.

Sweep points are split into tasks (``realisations_per_task`` realisations each), run on a
process pool (all cores by default) or a ``dask.distributed`` client; tasks and their
arithmetic do not depend on where they run, so every backend gives the same table.
"""
import concurrent.futures
import dataclasses
import itertools
import math
import multiprocessing
import os
import time

import numpy as np
import scipy.signal
import yaml

from sealab_ros.core import run_summary, waves
from sealab_ros.core import scenario as scenario_mod
from sealab_ros.core.damper_laws import LAWS, EndStopGuard
from sealab_ros.core.errors import (InputError, read_yaml_file, require_known_fields,
                                    require_range)
from sealab_ros.core.integrators import MODAL_BLOCK, Integrator
from sealab_ros.core.simulate import _collect, _linear_solution_valid, simulate
from sealab_ros.core.vessel_file import config_dir

SWEEPS_DIR = os.path.join(config_dir(), 'sweeps')
PARAMETERS = {
    'suspension_stiffness': 'N/m',
    'suspension_damping': 'N s/m',
    'damping_ratio': '-',
    'speed': 'm/s',
    'heading_deg': 'deg',
    'hs': 'm',
    'tp': 's',
}
CONTROL_PREFIX = 'control.'
GUARD_PREFIX = CONTROL_PREFIX + 'end_stop_guard.'
SWEEP_FIELDS = {'name', 'description', 'scenario', 'vessel', 'duration', 'internal_dt',
                'control_rate', 'output_rate', 'ramp_time', 'realisations', 'seed',
                'realisations_per_task', 'parameters', 'suspensions', 'damping_ratio_mass',
                'metrics', 'optimise', 'control', 'reference', 'sea'}
RANGE_FIELDS = {'start', 'stop', 'num', 'scale'}
OPTIMISE_FIELDS = {'parameters', 'metric', 'stroke_fraction', 'max_evaluations'}
DEFAULT_METRICS = ('rms_vertical_accel_g', 'iso2631_wk_rms_ms2', 'msi_percent_iso',
                   'stroke_max_abs_m')
DEFAULT_REALISATIONS_PER_TASK = 4
#: What a grid value or an optimise bound of a parameter must be (require_range bounds, the unit
#: PARAMETERS'); the point's own scenario, vessel (e.g. its damper range) and law come on top.
PARAMETER_RANGES = {
    'suspension_stiffness': {'low': 0.0},
    'suspension_damping': {'low': 0.0},
    'damping_ratio': {'low': 0.0, 'low_inclusive': False},
    'speed': {'low': 0.0},
    'hs': {'low': 0.0, 'low_inclusive': False},
    'tp': {'low': 0.0, 'low_inclusive': False},
}
#: Parameters that change a point's VesselModel (the others change its sea or law).
VESSEL_PARAMETERS = {'suspension_stiffness', 'suspension_damping', 'damping_ratio', 'speed'}
#: Parameters ``optimise`` may vary, besides the law's ``control.<gain>``.
OPTIMISABLE = ('suspension_stiffness', 'suspension_damping', 'damping_ratio')
#: Metric columns of every run's row (flatten_summary of run_summary.summarise), beside the
#: per-suspension and per-contact ones (see metric_columns). The ISO 2631 and NORDFORSK ones
#: need more than 64 output samples after the ramp, sea_measured.* a random sea of more than
#: 20 peak periods.
RUN_METRICS = ('simulated_s', 'rms_vertical_accel_g', 'peak_vertical_accel_g',
               'rms_lateral_accel_g', 'rms_roll_deg', 'rms_pitch_deg', 'iso2631_wk_rms_ms2',
               'msdv_z_ms15', 'msi_percent_iso', 'stroke_max_abs_m', 'stroke_rms_max_m',
               'end_stop_hits_total')
#: The NORDFORSK criteria run_summary.summarise judges (columns nordforsk.<criterion>.passed).
NORDFORSK_CRITERIA = ('rms_vertical_accel_bridge_g', 'rms_lateral_accel_bridge_g',
                      'rms_roll_deg')
#: seakeeping.measured_hs_tp's entries (columns sea_measured.<key>).
SEA_MEASURED = ('hs', 'tp', 'tz', 'fp', 'm0', 'm2', 'df')
#: Spectral engine: the modal transient after the ramp is dropped below this fraction of its
#: start (far below rounding).
TRANSIENT_FLOOR = 1e-30
#: Two-sided confidence of the bands in the plots.
CONFIDENCE = 0.95
#: Summary entries that are labels or timings, not metrics of the run.
NOT_METRICS = {'vessel', 'cabin_body', 'wall_s'}


@dataclasses.dataclass
class Sweep:
    """A validated sweep file."""

    name: str
    source: str
    base_raw: dict               # the base scenario as a raw mapping, sweep overrides applied
    parameters: dict             # name -> tuple of float values, in file order
    realisations: int
    seed: int
    realisations_per_task: int
    suspensions: tuple
    damping_ratio_mass: float
    metrics: tuple
    optimise: dict
    base_stiffness: dict         # suspension -> stiffness of the base vessel (N/m)
    reference: dict = None       # the grid point paired differences are taken against

    def points(self):
        """Every grid point as a dict parameter -> value (one empty dict if nothing is swept)."""
        names = list(self.parameters)
        return [dict(zip(names, combo))
                for combo in itertools.product(*(self.parameters[n] for n in names))]

    def seeds(self):
        return tuple(range(self.seed, self.seed + self.realisations))

    def tasks(self, points=None):
        """(point index, point, seeds) work units; fixed by the sweep, not by the backend."""
        points = self.points() if points is None else points
        seeds = self.seeds()
        step = self.realisations_per_task
        return [(i, point, seeds[k:k + step]) for i, point in enumerate(points)
                for k in range(0, len(seeds), step)]


# --------------------------------------------------------------------------------------------
# Sweep files


def sweep_path(name):
    if os.path.sep in name or name.endswith(('.yaml', '.yml')):
        return name
    return os.path.join(SWEEPS_DIR, f'{name}.yaml')


def load_sweep(name_or_path, overrides=None):
    """Read and validate a sweep file; ``overrides`` replace top-level fields (CLI options)."""
    path = sweep_path(name_or_path)
    raw, _ = read_yaml_file(path, name_or_path, 'sweep file')
    if isinstance(raw, dict) and overrides:
        raw = {**raw, **{k: v for k, v in overrides.items() if v is not None}}
    return parse_sweep(raw, source=path)


def _integer(source, field, value, low):
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise InputError(source, field, value, f'must be an integer >= {low}')
    return value


def _number(source, field, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(source, field, value, 'must be a finite number')
    return float(value)


def _values(source, field, spec):
    """A parameter's values from a list or a {start, stop, num[, scale]} mapping."""
    form = 'a non-empty list of numbers, or {start, stop, num >= 1, scale: linear|log}'
    if isinstance(spec, list):
        if not spec:
            raise InputError(source, field, spec, f'empty range: must be {form}')
        return tuple(_number(source, f'{field}[{i}]', v) for i, v in enumerate(spec))
    if not isinstance(spec, dict):
        raise InputError(source, field, spec, f'must be {form}')
    require_known_fields(source, spec, RANGE_FIELDS, field)
    for key in ('start', 'stop', 'num'):
        if key not in spec:
            raise InputError(source, f'{field}.{key}', None, f'is required: {form}')
    start = _number(source, f'{field}.start', spec['start'])
    stop = _number(source, f'{field}.stop', spec['stop'])
    num = spec['num']
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise InputError(source, f'{field}.num', num,
                         'empty range: must be an integer >= 1' if num == 0 else
                         'must be an integer >= 1')
    scale = spec.get('scale', 'linear')
    if scale not in ('linear', 'log'):
        raise InputError(source, f'{field}.scale', scale, 'must be linear or log')
    if scale == 'log':
        if start <= 0 or stop <= 0:
            raise InputError(source, f'{field}.start', start, 'log scale needs start, stop > 0')
        return tuple(float(v) for v in np.geomspace(start, stop, num))
    return tuple(float(v) for v in np.linspace(start, stop, num))


def parse_sweep(raw, source='sweep'):
    """Validate a sweep mapping into a :class:`Sweep` (every grid value is checked here)."""
    if not isinstance(raw, dict):
        raise InputError(source, '(top level)', type(raw).__name__, 'must be a mapping')
    require_known_fields(source, raw, SWEEP_FIELDS)
    if not isinstance(raw.get('scenario'), str):
        raise InputError(source, 'scenario', raw.get('scenario'),
                         'is required: a scenario name in config/scenarios or a path')
    base = scenario_mod.load_scenario(raw['scenario'])
    base_raw = yaml.safe_load(base.text)
    base_raw.pop('name', None)
    for key in ('vessel', 'duration', 'internal_dt', 'output_rate', 'control_rate', 'ramp_time',
                'control'):
        if key in raw:
            base_raw[key] = raw[key]
    if 'vessel' in raw and 'vessel_overrides' in base_raw:
        base_raw.pop('vessel_overrides')  # they name the base vessel's elements
    if 'sea' in raw:
        # Fields over the base scenario's sea, e.g. {amplitudes: rayleigh} for Monte Carlo.
        if not isinstance(raw['sea'], dict) or not raw['sea']:
            raise InputError(source, 'sea', raw['sea'],
                             "must be a mapping of fields over the base scenario's sea, e.g. "
                             '{amplitudes: rayleigh}')
        swept = set(raw['sea']) & set(raw.get('parameters') or {})
        if swept:
            name = sorted(swept)[0]
            raise InputError(source, f'sea.{name}', raw['sea'][name],
                             f'is swept (parameters.{name}): give it in one place')
        base_raw['sea'] = {**base_raw['sea'], **raw['sea']}
    base_raw['record'] = False
    base_scenario = scenario_mod.parse_scenario(base_raw, source=f'{source}: scenario')
    analysed = base_scenario.duration - base_scenario.ramp_time
    if analysed * base_scenario.output_rate < MIN_ANALYSED_SAMPLES:
        # run_summary leaves the ramp out only when enough is left; else it measured the ramp.
        rate = base_scenario.output_rate
        raise InputError(source, 'duration', base_scenario.duration,
                         f'must leave at least {MIN_ANALYSED_SAMPLES} output samples after '
                         f'the {base_scenario.ramp_time:g} s start-up ramp, which the '
                         f'statistics leave out ({MIN_ANALYSED_SAMPLES / rate:g} s at '
                         f'{rate:g} Hz)')
    model = base_scenario.model()
    realisations = _integer(source, 'realisations', raw.get('realisations', 1), 1)
    seed = _integer(source, 'seed', raw.get('seed', base_scenario.seed), 0)
    per_task = _integer(source, 'realisations_per_task',
                        raw.get('realisations_per_task', DEFAULT_REALISATIONS_PER_TASK), 1)
    suspensions = raw.get('suspensions', list(model.suspension_names))
    if (not isinstance(suspensions, list) or not suspensions
            or any(s not in model.suspension_names for s in suspensions)):
        raise InputError(source, 'suspensions', suspensions,
                         f'must be a non-empty list of: {", ".join(model.suspension_names)}')
    parameters_raw = raw.get('parameters') or {}
    if not isinstance(parameters_raw, dict):
        raise InputError(source, 'parameters', parameters_raw,
                         'must be a mapping parameter -> values')
    law = base_scenario.control.get('law', 'passive')
    allowed = parameter_names(law)
    parameters = {}
    for name, spec in parameters_raw.items():
        field = f'parameters.{name}'
        _check_parameter_name(source, field, name, spec, allowed, law)
        parameters[name] = tuple(_check_value(source, field, name, value)
                                 for value in _values(source, field, spec))
    if 'damping_ratio' in parameters and 'suspension_damping' in parameters:
        raise InputError(source, 'parameters.damping_ratio', parameters['damping_ratio'],
                         'give damping_ratio or suspension_damping, not both')
    sea_kind = base_scenario.sea.get('type')
    sea_fields = (scenario_mod.IMPACT_FIELDS if sea_kind == 'impact'
                  else waves.SPEC_FIELDS.get(sea_kind, set()))
    for name in ('hs', 'tp', 'heading_deg'):
        if name in parameters and name not in sea_fields:
            raise InputError(source, f'parameters.{name}', parameters[name],
                             f'the sea of {base_scenario.source} (type {sea_kind}) has no '
                             f'field {name}; it takes: {", ".join(sorted(sea_fields))}')
    cabin = model.spec.body(model.spec.cabin) if model.spec.cabin else None
    default_mass = cabin.mass / max(1, len(model.suspension_names)) if cabin else None
    ratio_mass = raw.get('damping_ratio_mass', default_mass)
    if 'damping_ratio_mass' in raw or 'damping_ratio' in parameters:
        ratio_mass = _ratio_mass(source, ratio_mass)
    columns = metric_columns(model)
    metrics = raw.get('metrics', list(DEFAULT_METRICS))
    if not isinstance(metrics, list) or not metrics \
            or not all(isinstance(m, str) for m in metrics):
        raise InputError(source, 'metrics', metrics,
                         f'must be a non-empty list of metric column names, e.g. '
                         f'[{", ".join(DEFAULT_METRICS)}]')
    for i, metric in enumerate(metrics):
        _check_metric(source, f'metrics[{i}]', metric, columns)
    sweep = Sweep(
        name=str(raw.get('name', os.path.splitext(os.path.basename(str(source)))[0])),
        source=str(source), base_raw=base_raw, parameters=parameters,
        realisations=realisations, seed=seed, realisations_per_task=per_task,
        suspensions=tuple(suspensions), damping_ratio_mass=ratio_mass,
        metrics=tuple(metrics), optimise={},
        base_stiffness=dict(zip(model.suspension_names, model.sus_k.tolist())))
    # The base point's law (a gain the dampers cannot take), then every value of every
    # parameter: each must make a run that starts (checked at the base point; damping ratios
    # also at the stiffest and softest corner of the grid).
    _check_point(sweep, {}, 'control', base_scenario.control, model)
    for name, values in parameters.items():
        for value in values:
            _check_point(sweep, {name: value}, f'parameters.{name}', value, model)
    if 'damping_ratio' in parameters and 'suspension_stiffness' in parameters:
        _check_damping_corners(sweep, parameters['suspension_stiffness'],
                               parameters['damping_ratio'], 'parameters.damping_ratio')
    sweep.optimise = _parse_optimise(sweep, raw.get('optimise'), law, model)
    sweep.reference = _parse_reference(source, raw.get('reference'), parameters)
    return sweep


def _parse_reference(source, raw, parameters):
    """The grid point (parameter -> value) the paired differences are taken against, or None
    (the first grid point). It must name every swept parameter with a grid value."""
    if raw is None:
        return None
    swept = [name for name, values in parameters.items() if len(values) > 1]
    if not isinstance(raw, dict) or set(raw) - set(parameters) or set(swept) - set(raw):
        raise InputError(source, 'reference', raw,
                         'must be a grid point: a mapping of every swept parameter '
                         f'({", ".join(swept) or "none swept"}) to one of its grid values')
    point = {}
    for name, values in parameters.items():
        value = raw.get(name, values[0])
        matches = [v for v in values
                   if isinstance(value, (int, float)) and not isinstance(value, bool)
                   and math.isclose(float(value), v, rel_tol=1e-9, abs_tol=1e-12)]
        if not matches:
            grid = ', '.join(f'{v:g}' for v in values)
            raise InputError(source, f'reference.{name}', value,
                             f'must be one of the grid values {grid}')
        point[name] = matches[0]
    return point


def parameter_names(law):
    """The parameters a sweep of a run under the damper ``law`` may vary: PARAMETERS, the law's
    gains (``control.<gain>``) and, closed loop, the end-stop guard's fields."""
    gains = LAWS[law].required + LAWS[law].optional if law in LAWS else ()
    allowed = sorted(PARAMETERS) + [CONTROL_PREFIX + g for g in gains]
    if law in LAWS and law != 'passive':   # a passive run is open loop: no guard to act
        allowed += [GUARD_PREFIX + g for g in EndStopGuard.optional]
    return allowed


def _check_parameter_name(source, field, name, value, allowed, law, what='unknown parameter'):
    """Refuse a parameter ``name`` not in ``allowed`` (parameter_names of ``law``)."""
    if name not in allowed:
        raise InputError(source, field, value, f'{what}; allowed: {", ".join(allowed)} '
                         f'(control gains of the law {law!r})')


def _check_value(source, field, name, value):
    """``value`` of parameter ``name`` if PARAMETER_RANGES allows it, else an InputError."""
    limits = PARAMETER_RANGES.get(name)
    if limits is None:
        return value
    unit = PARAMETERS.get(name, '-')
    return require_range(source, field, value, unit='' if unit == '-' else unit, **limits)


def _ratio_mass(source, value):
    return require_range(source, 'damping_ratio_mass', value, low=0.0, low_inclusive=False,
                         unit='kg')


def metric_columns(model):
    """The metric columns of a run of ``model`` as flatten_summary names them: what a sweep's
    ``metrics`` and ``optimise.metric`` may name."""
    names = list(RUN_METRICS)
    for s in model.suspension_names:
        names += [f'strokes.{s}.rms_m', f'strokes.{s}.max_abs_m', f'end_stop_hits.{s}']
    names += [f'contact_dry_fraction.{c}' for c in model.contact_names]
    names += [f'nordforsk.{c}.passed' for c in NORDFORSK_CRITERIA]
    names += [f'sea_measured.{k}' for k in SEA_MEASURED]
    return tuple(names)


def _check_metric(source, field, metric, columns):
    if isinstance(metric, str) and metric in columns:
        return metric
    import difflib
    close = difflib.get_close_matches(str(metric), columns, n=1)
    hint = f' (did you mean {close[0]}?)' if close else ''
    raise InputError(source, field, metric,
                     f'unknown metric{hint}; the runs compute: {", ".join(columns)}')


def _check_point(sweep, point, field, value, base_model=None):
    """Refuse a point whose run could not start: its scenario, vessel (the overrides, e.g. a
    damping outside the damper's range) and damper law are built as a run builds them, and
    what they refuse is reported as the sweep's ``field`` = ``value``. ``base_model``: the base
    point's VesselModel, used for a point that leaves the vessel as it is."""
    try:
        scenario = point_scenario(sweep, point)
        if base_model is None or set(point) & VESSEL_PARAMETERS:
            scenario.model()    # builds the vessel and checks the scenario's law against it
        else:
            scenario_mod.check_against_model(scenario, base_model)
    except InputError as error:
        if error.source == sweep.source and error.field == field:
            raise
        raise InputError(sweep.source, field, value, f'{error.allowed} (there {error.source}: '
                         f'{error.field} = {error.value!r})') from None


def _check_damping_corners(sweep, stiffness, ratio, field):
    """c = 2 zeta sqrt(k m) grows with k and zeta: within the damper's range at the softest,
    least damped and at the stiffest, most damped point, so within it everywhere between."""
    for k, zeta in ((min(stiffness), min(ratio)), (max(stiffness), max(ratio))):
        _check_point(sweep, {'suspension_stiffness': k, 'damping_ratio': zeta}, field, zeta)


def _parse_optimise(sweep, raw, law, model):
    """The ``optimise`` section: bounds checked as the grid's values (names against the
    ``law``, values on the base ``model``), the metric against the runs' columns."""
    if raw is None:
        return {}
    source = sweep.source
    if not isinstance(raw, dict):
        raise InputError(source, 'optimise', raw, 'must be a mapping')
    require_known_fields(source, raw, OPTIMISE_FIELDS, 'optimise')
    params = raw.get('parameters')
    if not isinstance(params, dict) or not params:
        raise InputError(source, 'optimise.parameters', params,
                         'must map parameters to [low, high] bounds')
    allowed = [n for n in parameter_names(law)
               if n in OPTIMISABLE or n.startswith(CONTROL_PREFIX)]
    bounds = {}
    for name, pair in params.items():
        field = f'optimise.parameters.{name}'
        _check_parameter_name(source, field, name, pair, allowed, law,
                              'not a parameter optimise can vary')
        if not isinstance(pair, list) or len(pair) != 2:
            raise InputError(source, field, pair, 'must be [low, high] with low < high')
        low, high = (_check_value(source, f'{field}[{i}]', name,
                                  _number(source, f'{field}[{i}]', value))
                     for i, value in enumerate(pair))
        if not low < high:
            raise InputError(source, field, pair, 'must be [low, high] with low < high')
        if name == 'damping_ratio':
            _ratio_mass(source, sweep.damping_ratio_mass)
        for i, value in enumerate((low, high)):
            _check_point(sweep, {name: value}, f'{field}[{i}]', value, model)
        bounds[name] = (low, high)
    if 'damping_ratio' in bounds and 'suspension_damping' in bounds:
        raise InputError(source, 'optimise.parameters.damping_ratio', params['damping_ratio'],
                         'give damping_ratio or suspension_damping, not both')
    # What the optimiser varies, with the grid's first values it keeps (optimise_fixed).
    ranges = {**{n: (v,) for n, v in optimise_fixed(sweep, bounds).items()}, **bounds}
    if 'damping_ratio' in ranges and 'suspension_stiffness' in ranges \
            and {'damping_ratio', 'suspension_stiffness'} & set(bounds):
        name = 'damping_ratio' if 'damping_ratio' in bounds else 'suspension_stiffness'
        _check_damping_corners(sweep, ranges['suspension_stiffness'], ranges['damping_ratio'],
                               f'optimise.parameters.{name}')
    fraction = require_range(source, 'optimise.stroke_fraction', raw.get('stroke_fraction', 0.9),
                             low=0.0, high=1.0, low_inclusive=False)
    evaluations = _integer(source, 'optimise.max_evaluations', raw.get('max_evaluations', 40), 4)
    metric = _check_metric(source, 'optimise.metric', raw.get('metric', 'rms_vertical_accel_g'),
                           metric_columns(model))
    return {'bounds': bounds, 'metric': metric, 'stroke_fraction': fraction,
            'max_evaluations': evaluations}


def optimise_fixed(sweep, bounds):
    """The grid's parameters an optimisation over ``bounds`` keeps, at their first values: all
    but the optimised ones and, when one of suspension_damping and damping_ratio is optimised,
    the other (both set the damping; the grid's would override the optimiser's)."""
    damping = {'suspension_damping', 'damping_ratio'}
    dropped = set(bounds) | (damping if damping & set(bounds) else set())
    return {p: v[0] for p, v in sweep.parameters.items() if p not in dropped}


def point_scenario(sweep, point):
    """The Scenario of one grid point (validated like a scenario file)."""
    raw = dict(sweep.base_raw)
    overrides = dict(raw.get('vessel_overrides') or {})
    sea = dict(raw['sea'])
    control = dict(raw.get('control') or {'law': 'passive'})
    stiffness = dict(sweep.base_stiffness)
    for name, value in point.items():
        if name == 'suspension_stiffness':
            for s in sweep.suspensions:
                overrides[f'elements.{s}.stiffness'] = value
                stiffness[s] = value
        elif name == 'suspension_damping':
            for s in sweep.suspensions:
                overrides[f'elements.{s}.damping'] = value
        elif name == 'speed':
            raw['speed'] = value
        elif name in ('hs', 'tp', 'heading_deg'):
            sea[name] = value
        elif name.startswith(GUARD_PREFIX):
            guard = control.get('end_stop_guard')
            control['end_stop_guard'] = {**(guard if isinstance(guard, dict) else {}),
                                         name[len(GUARD_PREFIX):]: value}
        elif name.startswith(CONTROL_PREFIX):
            control[name[len(CONTROL_PREFIX):]] = value
    if 'damping_ratio' in point:
        for s in sweep.suspensions:
            if not stiffness[s] > 0:
                raise InputError(sweep.source, 'parameters.damping_ratio', point['damping_ratio'],
                                 f'needs a stiffness > 0 for {s} (has {stiffness[s]:g} N/m)')
            overrides[f'elements.{s}.damping'] = float(
                2.0 * point['damping_ratio'] * math.sqrt(stiffness[s] * sweep.damping_ratio_mass))
    raw.update(sea=sea, control=control, vessel_overrides=overrides)
    label = ', '.join(f'{k}={v:g}' for k, v in point.items()) or 'base point'
    return scenario_mod.parse_scenario(raw, source=f'{sweep.source} [{label}]')


# --------------------------------------------------------------------------------------------
# Runs


def _passive_damping(scenario, model):
    """(constant damping or None for nominal, closed-loop law spec or None)."""
    control = scenario.control
    law = control.get('law', 'passive')
    if law != 'passive':
        return None, dict(control)
    if 'c' in control:
        return np.broadcast_to(float(control['c']), (model.n_suspensions,)).copy(), None
    return None, None


def _modal_pairs(integrator):
    """Mode representatives (one of each conjugate pair, and the real modes) and their weight.

    For a real input the modal coordinate of a conjugate mode is the conjugate, so the state is
    ``sum_j w_j Re(V_j z_j)`` over the representatives (w = 2 for a pair, 1 for a real mode).
    """
    modal = integrator._modal_form()
    if modal is False:
        return None
    lam, V, V_inv = modal[:3]
    reps = [j for j, value in enumerate(lam) if value.imag > 0.0 or value.imag == 0.0]
    if sum(2 if lam[j].imag > 0.0 else 1 for j in reps) != lam.size:
        return None
    weight = np.array([2.0 if lam[j].imag > 0.0 else 1.0 for j in reps])
    Vw = V[:, reps] * weight
    return (lam[reps], np.ascontiguousarray(Vw.real), np.ascontiguousarray(Vw.imag),
            np.ascontiguousarray(V_inv[reps].real), np.ascontiguousarray(V_inv[reps].imag))


def _record_grid(scenario):
    dt = scenario.internal_dt
    n = int(round(scenario_mod._record_length(scenario) / dt))
    return np.arange(n) * dt


ENGINES = ('auto', 'spectral', 'recursion')


def simulate_realisations(scenario, seeds, model=None, engine='auto'):
    """SimulationResult (output rate) of each seed's run of ``scenario``: the batch engine.

    Equal to ``simulate(model, *sea_record(scenario with that seed)[:3])`` (what the vessel
    plant node integrates) to rounding. Linear runs are integrated together by ``engine``:

    - ``'recursion'``: the modal FOH recursion (``lfilter``) over the realisations' full-rate
      input records, in time blocks; lift-off and end stops checked at every internal step.
    - ``'spectral'``: the same recursion solved in closed form. After the start-up ramp the
      inputs are sums of the sea's grid sinusoids, so the recursion's solution is its discrete
      steady state (the FOH transfer function at each component) plus the modal transient from
      the state at the ramp's end; the ramp itself runs through the recursion. Only the output
      samples are formed (exact rfft folding); every internal step is certified free of
      lift-off and end stops by the output samples and a bound on the second derivative
      between them; where the bound cannot tell, the check rows are formed at every internal
      step (exact rfft folding again), and a realisation that fails runs through
      ``simulate``.
    - ``'auto'``: spectral when the record's length is a multiple of the output step.
    """
    if engine not in ENGINES:
        raise InputError(scenario.source, 'engine', engine, f'must be one of {ENGINES}')
    model = scenario.model() if model is None else model
    damping, law = _passive_damping(scenario, model)
    random_sea = scenario.sea.get('type') not in ('impact', 'regular')
    integrator = Integrator(model, scenario.internal_dt, 'exact')
    pairs = _modal_pairs(integrator) if (random_sea and damping is None and law is None) \
        else None
    if pairs is None:
        return [_simulate_one(scenario, model, s, damping, law) for s in seeds]
    n_t = _record_grid(scenario).size
    whole = n_t % scenario.output_every == 0
    if engine == 'spectral' and not whole:
        raise InputError(scenario.source, 'engine', engine,
                         f'the spectral engine needs a record of whole output steps: '
                         f'{n_t} samples is not a multiple of {scenario.output_every}')
    if engine == 'spectral' or (engine == 'auto' and whole):
        return _simulate_spectral_batch(scenario, model, integrator, pairs, list(seeds))
    return _simulate_recursion_batch(scenario, model, integrator, pairs, list(seeds))


def _simulate_one(scenario, model, seed, damping, law, u=None, ud=None):
    seeded = dataclasses.replace(scenario, seed=int(seed))
    if u is None:
        t, u, ud, _ = scenario_mod.sea_record(seeded, model)
    else:
        t = _record_grid(scenario)
    every = scenario.output_every
    if law is not None:
        from sealab_ros.core.closed_loop import run_law
        return run_law(model, law, 'truth', t, u, ud, scenario.control_every,
                       scenario.internal_dt, scenario=seeded, seed=int(seed),
                       output_every=every)[1]
    return simulate(model, t, u, ud, dt=scenario.internal_dt, damping=damping,
                    output_every=every)


def _ensemble_inputs(scenario, model, seeds):
    spec = scenario_mod._sea_spec(scenario, model.reference_speed)
    key = repr(sorted((k, v) for k, v in spec.items() if k != 'seed'))
    ensemble = _SEA_CACHE.get(key)
    if ensemble is None:
        # The spectrum's quadrature once per sea and process; tasks only draw their phases.
        ensemble = waves.random_sea_from_spec(spec, source=f'{scenario.source}: sea',
                                              seeds=[])
        _SEA_CACHE.clear()
        _SEA_CACHE[key] = ensemble
    return ensemble.reseeded(seeds)


_SEA_CACHE = {}


def _recurse(integrator, pairs, z, u, ud):
    """Modal FOH recursion of a batch: inputs (R, L+1, n_in) from modal state z (R, m).

    Returns the states (R, L, 2n) at the block's samples 1..L and the new modal state.
    """
    lam, Vr, Vi, Wr, Wi = pairs
    model = integrator.model
    Q = u @ model.E_u.T + ud @ model.E_v.T                            # (R, L+1, n)
    QT = np.ascontiguousarray(Q.transpose(0, 2, 1))                   # (R, n, L+1)
    drive = (integrator.Bd0 @ QT)[..., :-1] + (integrator.Bd1 @ QT)[..., 1:]
    e_re, e_im = Wr @ drive, Wi @ drive                               # (R, m, L)
    zb = np.empty(e_re.shape, complex)
    for j, lam_j in enumerate(lam):
        zb[:, j] = scipy.signal.lfilter([1.0], [1.0, -lam_j], e_re[:, j] + 1j * e_im[:, j],
                                        axis=-1, zi=(lam_j * z[:, j])[:, None])[0]
    x = (Vr @ zb.real - Vi @ zb.imag).transpose(0, 2, 1)
    return x, zb[:, :, -1]


def _ramped(elevation, rate, ramp, ramp_rate, n_inputs):
    """Inputs (R, L, n_in) from probe records (R, P, L): the products of sea_record."""
    n_r, n_p, length = elevation.shape
    u = np.zeros((n_r, length, n_inputs))
    ud = np.zeros_like(u)
    el = elevation.transpose(0, 2, 1)
    u[:, :, :n_p] = el * ramp[:, None]
    ud[:, :, :n_p] = rate.transpose(0, 2, 1) * ramp[:, None] + el * ramp_rate[:, None]
    return u, ud


def _simulate_recursion_batch(scenario, model, integrator, pairs, seeds, block=MODAL_BLOCK):
    start_wall = time.perf_counter()
    dt = scenario.internal_dt
    t = _record_grid(scenario)
    n_t = t.size
    ensemble = _ensemble_inputs(scenario, model, seeds)
    px, py = model.probe_xy[:, 0], model.probe_xy[:, 1]
    elevation, rate = waves.synthesize_ensemble(ensemble, px, py, n_t * dt, dt,
                                                speed=model.reference_speed,
                                                earth_fixed=model.probe_earth_fixed)
    ramp, ramp_rate = scenario_mod.startup_ramp(t, scenario.ramp_time)
    n_r, n_in, n = len(seeds), model.n_inputs, model.n
    every = scenario.output_every
    out_index = np.arange(0, n_t, every)
    x_out = np.zeros((n_r, out_index.size, 2 * n))
    u_out = np.zeros((n_r, out_index.size, n_in))
    ud_out = np.zeros_like(u_out)
    valid = np.ones(n_r, bool)
    nl = integrator.nonlinear
    z = np.zeros((n_r, pairs[0].size), complex)      # starts from rest, as simulate's x0 = 0
    x_prev = np.zeros((n_r, 2 * n))
    for k0 in range(0, n_t - 1, block):
        k1 = min(k0 + block, n_t - 1)                  # block covers samples k0..k1
        rows = slice(k0, k1 + 1)
        u, ud = _ramped(elevation[:, :, rows], rate[:, :, rows], ramp[rows], ramp_rate[rows],
                        n_in)
        x, z = _recurse(integrator, pairs, z, u, ud)
        for r in range(n_r):
            if valid[r]:
                xs = np.vstack([x_prev[r:r + 1], x[r]])
                valid[r] = _linear_solution_valid(model, nl, xs, u[r], ud[r])
        x_prev = x[:, -1]
        keep = out_index[(out_index > k0) & (out_index <= k1)]
        x_out[:, keep // every] = x[:, keep - k0 - 1]
        u_out[:, keep // every] = u[:, keep - k0]
        ud_out[:, keep // every] = ud[:, keep - k0]
        if k0 == 0:
            u_out[:, 0], ud_out[:, 0] = u[:, 0], ud[:, 0]
    wall = (time.perf_counter() - start_wall) / n_r
    results = []
    t_out = t[out_index]
    for r, seed in enumerate(seeds):
        if valid[r]:
            results.append(_collect(model, integrator, t_out, x_out[r], u_out[r], ud_out[r],
                                    None, None, None, 'modal-batch', wall, 1, dt))
            continue
        # Something nonlinear acted (lift-off, end stop): this one runs stepwise, as simulate
        # would, on the very same input record.
        u, ud = _ramped(elevation[r:r + 1], rate[r:r + 1], ramp, ramp_rate, n_in)
        results.append(_simulate_one(scenario, model, seed, None, None, u=u[0], ud=ud[0]))
    return results


def _exact_phase(j, k, n):
    """e^{2 pi i j k / n} for integer arrays, the product reduced mod n exactly first."""
    return np.exp(2j * math.pi * (np.multiply.outer(k, j) % n) / n)


def _chirp(m, n):
    """e^{i pi m^2 / n} with m^2 reduced mod 2n in integers (no phase loss for large m)."""
    m = np.asarray(m, np.int64)
    return np.exp(1j * math.pi * ((m * m) % (2 * n)) / n)


def _chirp_sum(coefficients, j, n, count):
    """Re(sum_c C_c e^{2 pi i j_c k / n}) for k = 0 .. count - 1, by Bluestein's chirp-z.

    scipy.signal.czt forms its chirp as a float power and loses ~1e-10 at these sizes; here
    the chirp's phase is reduced in integers so the result is exact to rounding.
    """
    import scipy.fft
    j = np.asarray(j, np.int64)
    j0 = int(j.min())
    jp = j - j0
    size = int(jp.max()) + 1
    rows = coefficients.reshape(-1, coefficients.shape[-1])
    dense = np.empty((rows.shape[0], size), complex)
    for i, row in enumerate(rows):                     # components sharing a bin add up
        dense[i] = (np.bincount(jp, weights=row.real, minlength=size)
                    + 1j * np.bincount(jp, weights=row.imag, minlength=size))
    a = dense * _chirp(np.arange(size), n)
    b = np.conj(_chirp(np.arange(-(size - 1), count), n))
    length = scipy.fft.next_fast_len(size + count - 1)
    conv = scipy.fft.ifft(scipy.fft.fft(a, length, axis=-1) * scipy.fft.fft(b, length),
                          axis=-1)[:, size - 1:size - 1 + count]
    k = np.arange(count)
    y = conv * _chirp(k, n) * np.exp(2j * math.pi * ((j0 * k) % n) / n)
    return y.real.reshape(coefficients.shape[:-1] + (count,))


def _check_rows(model, nl):
    """The conditions of simulate's modal-pass check as rows g = g0 + Ax x + Au u + Aud ud,
    every one of which must stay >= 0 (> 0 where ``strict``: immersion) at every step."""
    n, n_in = model.n, model.n_inputs
    rows = []

    def add(g0, q_row=None, v_row=None, u_row=None, ud_row=None, strict=False):
        ax = np.zeros(2 * n)
        au, aud = np.zeros(n_in), np.zeros(n_in)
        if q_row is not None:
            ax[:n] = q_row
        if v_row is not None:
            ax[n:] = v_row
        if u_row is not None:
            au[:] = u_row
        if ud_row is not None:
            aud[:] = ud_row
        rows.append((g0, ax, au, aud, strict))

    if model.n_suspensions and nl.has_stops:
        for i in range(model.n_suspensions):
            if np.isfinite(model.sus_upper_limit[i]):
                add(model.sus_upper_limit[i], -model.sus_G[i], None, -model.sus_H[i])
            if np.isfinite(model.sus_lower_limit[i]):
                add(-model.sus_lower_limit[i], model.sus_G[i], None, model.sus_H[i])
    if len(model.contact_names) and nl.has_lift_off:
        for c in range(len(model.contact_names)):
            G, H = model.con_G[c], model.con_H[c]
            if model.con_lift_off[c] and not model.con_active[c]:
                add(-model.con_immersion[c], G, None, H)          # stays dry
            elif model.con_lift_off[c]:
                add(model.con_immersion[c], -G, None, -H, strict=True)   # stays wet
                add(model.con_preload[c], -nl.k_ref[c] * G, -nl.c_ref[c] * G,
                    -nl.k_ref[c] * H, -nl.c_ref[c] * H)           # water still pushes
    if not rows:
        return None
    return tuple(np.array(col) for col in zip(*rows))


def _simulate_spectral_batch(scenario, model, integrator, pairs, seeds):
    start_wall = time.perf_counter()
    dt = scenario.internal_dt
    t = _record_grid(scenario)
    n_t = t.size
    every = scenario.output_every
    n_out = n_t // every
    n_r, n_p, n_in, n = len(seeds), model.n_probes, model.n_inputs, model.n
    ramp_end = int(np.searchsorted(t, scenario.ramp_time)) if scenario.ramp_time > 0 else 0
    ramp_end = min(ramp_end, n_t - 1)
    ensemble = _ensemble_inputs(scenario, model, seeds)
    px, py = model.probe_xy[:, 0], model.probe_xy[:, 1]
    source = f'{scenario.source}: sea'
    _, _, delta, omega_e, flip, index = waves._fft_grid(
        source, ensemble, px, py, n_out, every * dt, model.reference_speed)
    bins = np.rint(omega_e * (n_t * dt) / (2.0 * math.pi)).astype(np.int64)
    theta = 2.0 * math.pi * bins / n_t                       # phase per internal step
    # Each component's coefficient in any response is one transfer (shared by the
    # realisations) times the realisation's w = a e^{i phi}: transfers are formed once per
    # task, not once per realisation (with Rayleigh amplitudes a differs per realisation too).
    w = ensemble.amplitudes() * np.exp(1j * ensemble.phases)                  # (R, M)
    U_unit = np.zeros((n_in, omega_e.size), complex)
    U_unit[:n_p] = np.exp(1j * delta)                       # probe elevation per unit w
    Ud_unit = np.zeros_like(U_unit)
    Ud_unit[:n_p] = U_unit[:n_p] * waves.rate_factor(ensemble, omega_e, model.probe_earth_fixed,
                                                     n_p)
    # Complex operands on both sides: numpy's real-by-complex matmul skips BLAS.
    Q_unit = model.E_u.astype(complex) @ U_unit + model.E_v.astype(complex) @ Ud_unit
    lam, V, V_inv = integrator._modal_form()[:3]
    ez = np.exp(1j * theta)
    # FOH transfer of the recursion at each component, modally: (e^{i th} - lam)^-1 V^-1 B(th).
    modal_b = ((V_inv @ integrator.Bd0)[None] + (V_inv @ integrator.Bd1)[None]
               * ez[:, None, None]) / (ez[:, None] - lam[None])[:, :, None]   # (M, 2n, n)
    X_unit = V @ np.einsum('jmd,dj->mj', modal_b, Q_unit)                     # (2n, M)
    Xh = X_unit[None] * w[:, None]                                            # (R, 2n, M)
    z_el = U_unit[None, :n_p] * w[:, None]                  # probe elevations (R, P, M)
    zd_el = Ud_unit[None, :n_p] * w[:, None]                # and their rates
    nl = integrator.nonlinear
    valid = np.ones(n_r, bool)
    out_index = np.arange(0, n_t, every)
    n_pre = int(np.count_nonzero(out_index < ramp_end))
    pre, post = slice(0, n_pre), slice(n_pre, None)     # slices: views, not copies
    x_out = np.zeros((n_r, out_index.size, 2 * n))
    u_out = np.zeros((n_r, out_index.size, n_in))
    ud_out = np.zeros_like(u_out)
    # The ramp: the recursion on full-rate inputs (exact chirp-z sums of the components).
    x_end = np.zeros((n_r, 2 * n))
    if ramp_end > 0:
        count = ramp_end + 1
        ramp, ramp_rate = scenario_mod.startup_ramp(t[:count], scenario.ramp_time)
        u, ud = _ramped(_chirp_sum(z_el, bins, n_t, count),
                        _chirp_sum(zd_el, bins, n_t, count), ramp, ramp_rate, n_in)
        x = np.zeros((n_r, count, 2 * n))
        z = np.zeros((n_r, pairs[0].size), complex)
        for k0 in range(0, count - 1, MODAL_BLOCK):
            k1 = min(k0 + MODAL_BLOCK, count - 1)
            x[:, k0 + 1:k1 + 1], z = _recurse(integrator, pairs, z, u[:, k0:k1 + 1],
                                              ud[:, k0:k1 + 1])
        for r in range(n_r):
            valid[r] = _linear_solution_valid(model, nl, x[r], u[r], ud[r])
        x_end = x[:, -1]
        x_out[:, pre] = x[:, out_index[pre]]
        u_out[:, pre], ud_out[:, pre] = u[:, out_index[pre]], ud[:, out_index[pre]]
    # After it: steady state on the output grid plus the modal transient from x_end.
    post_index = out_index[post]
    c = (x_end - _unit_sum(X_unit, w, bins, n_t, ramp_end)) @ V_inv.T          # (R, 2n)
    log_lam = np.log(lam)
    steady = waves.grid_sum(Xh, index, flip, n_out)[:, :, post]                # (R, 2n, N)
    x_out[:, post] = steady.transpose(0, 2, 1)
    # The transient only while it is above 1e-30 of its start: below rounding, no denormals.
    decayed = math.log(TRANSIENT_FLOOR) / float(np.max(log_lam.real))
    live = (post_index - ramp_end) <= decayed
    powers = np.exp(np.multiply.outer(post_index[live] - ramp_end, log_lam))   # (N', 2n)
    rows_live = n_pre + np.flatnonzero(live)
    x_out[:, rows_live] += ((powers[None] * c[:, None, :]) @ V.T).real
    u_out[:, post, :n_p] = waves.grid_sum(z_el, index, flip, n_out)[:, :, post] \
        .transpose(0, 2, 1)
    ud_out[:, post, :n_p] = waves.grid_sum(zd_el, index, flip, n_out)[:, :, post] \
        .transpose(0, 2, 1)
    checks = _check_rows(model, nl)
    if checks is not None:
        certain, g_unit = _certified(checks, X_unit, U_unit, Ud_unit, w,
                                     c, V, log_lam, bins, theta, dt, n_t, every, ramp_end,
                                     x_end, x_out[:, post], u_out[:, post], ud_out[:, post])
        full_grid = None
        for r in np.flatnonzero(valid & ~certain):
            # Not certified by the bound: evaluate the check rows at every internal step.
            if full_grid is None:
                full_grid = waves._fft_grid(source, ensemble, px, py, n_t, dt,
                                            model.reference_speed)[4:]
            valid[r] = _checked_every_step(checks, g_unit * w[r], c[r], V, log_lam, ramp_end,
                                           n_t, *full_grid)
    wall = (time.perf_counter() - start_wall) / n_r
    t_out = t[out_index]
    results = []
    for r, seed in enumerate(seeds):
        if valid[r]:
            results.append(_collect(model, integrator, t_out, x_out[r], u_out[r], ud_out[r],
                                    None, None, None, 'spectral-batch', wall, 1, dt))
        else:
            results.append(_simulate_one(scenario, model, seed, None, None))
    return results


def _unit_sum(unit, w, j, n, k):
    """Re(sum_c unit_c w_rc e^{2 pi i j_c k / n}) at one internal step k: (R, rows of unit)."""
    return ((w * _exact_phase(j, np.atleast_1d(k), n)[0]) @ unit.T).real


def _certified(checks, X_unit, U_unit, Ud_unit, w, c, V, log_lam, bins, theta, dt,
               n_t, every, ramp_end, x_end, x_post, u_post, ud_post):
    """Per realisation: every check row stays > 0 at every internal step after the ramp.

    Nodes: the output samples after the ramp, the ramp's end and the last sample (all are
    internal steps), at most ``every`` steps apart. Between two nodes a row deviates from the
    chord by at most h^2 / 8 max|g''|, and |g''| <= sum_c |G_c| w_c^2 + sum_m |T_m| |mu_m|^2
    (steady components, decaying modal transient with e^{mu dt} = lambda). With G_c =
    g_unit_c w_rc the steady part is sum_c |g_unit_c| |w_rc| omega_c^2 (the same for every
    realisation where the amplitudes are fixed).
    Returns the certificates (R,) and the check rows' transfers g_unit (G, M)."""
    g0, ax, au, aud, _ = checks
    g_unit = (ax.astype(complex) @ X_unit + au.astype(complex) @ U_unit
              + aud.astype(complex) @ Ud_unit)                                 # (G, M)
    omega = theta / dt
    mu = log_lam / dt
    bound = np.abs(w) @ (np.abs(g_unit) * omega ** 2).T + (
        np.abs((ax @ V)[None] * c[:, None, :]) * np.abs(mu) ** 2).sum(-1)   # (R, G)
    last = n_t - 1
    x_last = _unit_sum(X_unit, w, bins, n_t, last) + (
        np.exp((last - ramp_end) * log_lam) * c @ V.T).real
    u_last, ud_last = (_unit_sum(x, w, bins, n_t, last) for x in (U_unit, Ud_unit))
    u_end, ud_end = (_unit_sum(x, w, bins, n_t, ramp_end) for x in (U_unit, Ud_unit))
    # Contiguous right operands: numpy's matmul by a transposed (F-order) matrix is ~5x slower.
    g_post = x_post @ np.ascontiguousarray(ax.T)
    g_post += u_post @ np.ascontiguousarray(au.T)
    g_post += ud_post @ np.ascontiguousarray(aud.T)
    lowest = np.minimum.reduce([g0 + g_post.min(axis=1),
                                g0 + x_end @ ax.T + u_end @ au.T + ud_end @ aud.T,
                                g0 + x_last @ ax.T + u_last @ au.T + ud_last @ aud.T])   # (R, G)
    h = every * dt
    return np.all(lowest - h * h / 8.0 * bound > 0.0, axis=1), g_unit


def _checked_every_step(checks, gh, c, V, log_lam, ramp_end, n_t, flip, index):
    """One realisation's check rows at every internal step after the ramp (exact folding)."""
    g0, ax, _, _, strict = checks
    g = g0[:, None] + waves.grid_sum(gh, index, flip, n_t)[:, ramp_end:]
    decayed = math.log(TRANSIENT_FLOOR) / float(np.max(log_lam.real))
    steps = np.arange(0, min(n_t - ramp_end, int(decayed) + 1))
    g[:, steps] += ((np.exp(np.multiply.outer(steps, log_lam)) * c) @ (ax @ V).T).real.T
    return bool(np.all(np.where(strict[:, None], g > 0.0, g >= 0.0)))


def flatten_summary(summary):
    """One table row from a run summary: nested entries become dotted columns."""
    row = {}

    def put(prefix, value):
        if isinstance(value, dict):
            for key, inner in value.items():
                put(f'{prefix}.{key}' if prefix else str(key), inner)
        elif isinstance(value, (bool, np.bool_)):
            row[prefix] = bool(value)
        elif isinstance(value, (int, np.integer)):
            row[prefix] = int(value)
        elif isinstance(value, (float, np.floating)):
            row[prefix] = float(value)
        elif value is None:
            row[prefix] = float('nan')
        else:
            row[prefix] = value

    for key, value in summary.items():
        if key in NOT_METRICS:
            continue
        if key == 'nordforsk_fast_small_craft':
            for item in value:
                row[f'nordforsk.{item["criterion"]}.passed'] = bool(item['passed'])
            continue
        put(key, value)
    strokes = summary.get('strokes') or {}
    row['stroke_max_abs_m'] = max((s['max_abs_m'] for s in strokes.values()), default=0.0)
    row['stroke_rms_max_m'] = max((s['rms_m'] for s in strokes.values()), default=0.0)
    row['end_stop_hits_total'] = int(sum((summary.get('end_stop_hits') or {}).values()))
    return row


#: Fewest output samples after the ramp a sweep's runs must leave for their statistics.
MIN_ANALYSED_SAMPLES = 16
#: Characters of a failed run's error kept in its row.
ERROR_CHARS = 300


class SweepInterrupted(Exception):
    """Ctrl-C during a sweep: ``rows`` of the runs that finished, ``total`` runs asked for."""

    def __init__(self, rows, total):
        super().__init__(f'interrupted after {len(rows)} of {total} runs')
        self.rows, self.total = rows, total


def run_task(sweep, point_index, point, seeds):
    """Rows (one per seed) of one work unit; a plain function so any backend can call it.

    A task whose run fails (a diverging point, say) is run again seed by seed, and a seed that
    fails on its own is a row with its ``error`` and no metrics: the sweep goes on."""
    try:
        return _task_rows(sweep, point_index, point, seeds)
    except Exception as error:  # noqa: BLE001 - one failing run must not end the sweep
        if len(seeds) > 1:
            return [row for seed in seeds for row in run_task(sweep, point_index, point, [seed])]
        return [{'point': point_index, **point, 'seed': int(seeds[0]),
                 'error': f'{type(error).__name__}: {error}'[:ERROR_CHARS]}]


def _task_rows(sweep, point_index, point, seeds):
    scenario = point_scenario(sweep, point)
    model = scenario.model()
    rows = []
    # A damping ratio's damping depends on each suspension's stiffness: the table says what ran.
    applied = ({f'damping_applied.{s}': float(model.sus_c[model.suspension_names.index(s)])
                for s in sweep.suspensions} if 'damping_ratio' in point else {})
    for seed, result in zip(seeds, simulate_realisations(scenario, seeds, model)):
        row = {'point': point_index, **point, 'seed': int(seed), **applied}
        row.update(flatten_summary(run_summary.summarise(result, scenario)))
        rows.append(row)
    return rows


def _progress(total, enabled, desc):
    from tqdm import tqdm
    return tqdm(total=total, disable=not enabled, desc=desc, unit='run', smoothing=0.1)


def run_tasks(sweep, tasks, workers=None, client=None, progress=True):
    """Rows of all tasks, in task order, from a dask ``client``, a process pool or in-process.

    ``workers``: processes of the pool, an integer >= 1 (None: all cores)."""
    if workers is not None:
        _integer('batch.run_tasks', 'workers', workers, 1)
    rows_per_task = [None] * len(tasks)
    total = sum(len(task[2]) for task in tasks)
    try:
        with _progress(total, progress, sweep.name) as bar:
            if client is not None:
                futures = client.map(run_task, [sweep] * len(tasks), *zip(*tasks), pure=False)
                index = {future.key: i for i, future in enumerate(futures)}
                from dask.distributed import as_completed
                try:
                    for future in as_completed(futures):
                        i = index[future.key]
                        rows_per_task[i] = future.result()
                        bar.update(len(tasks[i][2]))
                except KeyboardInterrupt:
                    client.cancel(futures)
                    raise
            elif workers == 1 or len(tasks) == 1:
                for i, task in enumerate(tasks):
                    rows_per_task[i] = run_task(sweep, *task)
                    bar.update(len(task[2]))
            else:
                workers = min((os.cpu_count() or 1) if workers is None else workers, len(tasks))
                pool = concurrent.futures.ProcessPoolExecutor(
                    max_workers=workers, mp_context=multiprocessing.get_context('spawn'))
                with _worker_environment():
                    try:
                        futures = {pool.submit(run_task, sweep, *task): i
                                   for i, task in enumerate(tasks)}
                        for future in concurrent.futures.as_completed(futures):
                            i = futures[future]
                            rows_per_task[i] = future.result()
                            bar.update(len(tasks[i][2]))
                    except KeyboardInterrupt:
                        # Not the context manager's shutdown(wait=True): it would run the rest.
                        pool.shutdown(wait=False, cancel_futures=True)
                        raise
                    pool.shutdown(wait=True)
    except KeyboardInterrupt:
        raise SweepInterrupted([row for rows in rows_per_task if rows for row in rows],
                               total) from None
    return [row for rows in rows_per_task for row in rows]


class _worker_environment:
    """Environment the pool's workers start with (spawned processes read it at start-up).

    One BLAS thread each (the pool already uses every core), and glibc keeps freed memory for
    reuse: the engine's temporaries are tens of MB, and returning them to the kernel after
    every task means page-faulting them in again (the dominant cost on a busy VM).
    """

    SETTINGS = {'OMP_NUM_THREADS': '1', 'OPENBLAS_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1',
                'MALLOC_MMAP_THRESHOLD_': str(2 ** 32), 'MALLOC_TRIM_THRESHOLD_': str(2 ** 32)}

    def __enter__(self):
        self.saved = {k: os.environ.get(k) for k in self.SETTINGS}
        os.environ.update(self.SETTINGS)

    def __exit__(self, *exc):
        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_sweep(sweep, workers=None, client=None, progress=True):
    """The sweep's table (pandas DataFrame): one row per point and seed, sorted so."""
    rows = run_tasks(sweep, sweep.tasks(), workers=workers, client=client, progress=progress)
    return rows_frame(rows)


def rows_frame(rows):
    """The table of run rows, sorted by point and seed."""
    import pandas as pd
    frame = pd.DataFrame(rows)
    if frame.empty:
        return frame
    return frame.sort_values(['point', 'seed'], kind='stable').reset_index(drop=True)


def make_client(scheduler=None, local_workers=None):
    """A dask.distributed Client: of a running scheduler, or of a new LocalCluster of
    ``local_workers`` processes (an integer >= 1; None: all cores)."""
    if local_workers is not None:
        _integer('batch.make_client', 'local_workers', local_workers, 1)
    from dask.distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler)
    n_workers = (os.cpu_count() or 1) if local_workers is None else local_workers
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return Client(cluster)


# --------------------------------------------------------------------------------------------
# Statistics, outputs


def point_statistics(frame, sweep, metric):
    """Mean, standard deviation, count and confidence half-width of ``metric`` per point."""
    import scipy.stats
    if metric not in frame.columns:
        raise InputError(sweep.source, 'metrics', metric,
                         f'no such column; columns: {", ".join(map(str, frame.columns))}')
    keys = ['point'] + list(sweep.parameters)
    grouped = frame.groupby(keys, sort=True)[metric]
    stats = grouped.agg(['mean', 'std', 'count']).reset_index()
    dof = np.maximum(stats['count'].to_numpy() - 1, 1)
    t_factor = scipy.stats.t.ppf(0.5 + CONFIDENCE / 2.0, dof)
    half = t_factor * stats['std'].fillna(0.0).to_numpy() / np.sqrt(stats['count'].to_numpy())
    stats['ci_half_width'] = np.where(stats['count'] > 1, half, np.nan)
    return stats


def is_flag(frame, metric):
    """Whether ``metric`` is a pass/fail column: its values, failed runs' NaN left out, all
    true/false (a failed run makes the column's dtype object)."""
    values = frame[metric].dropna()
    return bool(len(values)) and bool(values.map(lambda v: isinstance(v, (bool, np.bool_))).all())


def paired_statistics(frame, sweep, metric, reference=None):
    """Each point's difference in ``metric`` from a reference point, paired by seed.

    The points of a sweep run the same seeds (the same sea realisations), so the difference of
    two points is taken seed by seed, d_i = x_i - x_ref,i, over the seeds both ran: its mean,
    standard deviation, count and Student-t confidence half-width (CONFIDENCE). What the two
    points' seas add alike cancels, so a difference can be significant where the per-point
    bands of :func:`point_statistics` overlap; an effect that scales with the sea (a metric
    against hs) cancels nothing, and the ratio says more: ``ratio`` is the geometric mean of
    x_i / x_ref,i with its interval (``ratio_low``, ``ratio_high``; a t interval on the logs,
    where every value is > 0). ``reference``: a grid point (parameter -> value; default the
    sweep's ``reference``, else the first point of the grid, the same for every metric).
    ``relative_percent`` is the mean difference over the reference's mean over the same seeds;
    ``significant`` whether the interval excludes zero (None with fewer than two pairs), and
    ``p_value`` the paired t-test's. Each point is one test at CONFIDENCE: over many points
    some read significant by chance. A pass/fail metric (:func:`is_flag`) is compared by the
    exact McNemar test instead (``test`` 'mcnemar'): ``mean_difference`` is the difference in
    the share that passes, ``discordant`` the seeds where the two points disagree, and
    ``p_value`` the two-sided binomial test of the discordant pairs (McNemar 1947), exact for
    the few seeds of a sweep; no interval.
    """
    import scipy.stats
    keys = ['point'] + list(sweep.parameters)
    if metric not in frame.columns:
        raise InputError(sweep.source, 'metrics', metric,
                         f'no such column; columns: {", ".join(map(str, frame.columns))}')
    flag = is_flag(frame, metric)
    kept = frame.dropna(subset=[metric])
    kept = kept.assign(**{metric: kept[metric].astype(float)})
    values = kept.pivot_table(index='seed', columns='point', values=metric, aggfunc='first')
    reference = sweep.reference if reference is None else reference
    points = frame[keys].drop_duplicates('point').set_index('point').sort_index()
    if reference is None:
        ref = int(points.index[0])
    else:
        match = points.index[np.all([np.isclose(points[k].to_numpy(float), v)
                                     for k, v in reference.items()], axis=0)]
        if not len(match):
            raise InputError(sweep.source, 'reference', reference, 'is not a point of the grid')
        ref = int(match[0])
    if ref not in values.columns:
        raise InputError(sweep.source, 'reference', reference or f'point {ref}',
                         f'has no run with {metric} (every run of it failed)')
    rows = []
    t_factor = (lambda n: float(scipy.stats.t.ppf(0.5 + CONFIDENCE / 2.0, n - 1)))
    for point, params in points.iterrows():
        if point in values.columns:
            both = values[point].notna() & values[ref].notna()
            x, x_ref = values[point][both].to_numpy(float), values[ref][both].to_numpy(float)
        else:
            x = x_ref = np.zeros(0)
        d = x - x_ref
        n = len(d)
        if flag:
            rows.append({'point': int(point), **params.to_dict(), 'reference_point': ref,
                         'pairs': n, 'test': 'mcnemar', **_mcnemar(x, x_ref, point == ref)})
            continue
        std = float(d.std(ddof=1)) if n > 1 else math.nan
        half = t_factor(n) * std / math.sqrt(n) if n > 1 else math.nan
        mean = float(d.mean()) if n else math.nan
        ref_mean = float(x_ref.mean()) if n else math.nan
        ratio = low = high = math.nan
        if n and np.all(x > 0.0) and np.all(x_ref > 0.0):
            logs = np.log(x / x_ref)
            ratio = float(np.exp(logs.mean()))
            if n > 1:
                spread = t_factor(n) * float(logs.std(ddof=1)) / math.sqrt(n)
                low, high = ratio * math.exp(-spread), ratio * math.exp(spread)
        p_value = (float(scipy.stats.ttest_rel(x, x_ref).pvalue)
                   if n > 1 and point != ref and std > 0.0 else math.nan)
        rows.append({'point': int(point), **params.to_dict(), 'reference_point': ref,
                     'pairs': n, 'test': 't', 'mean_difference': mean, 'std_difference': std,
                     'ci_half_width': half, 'p_value': p_value,
                     'relative_percent': 100.0 * mean / ref_mean if n and ref_mean else math.nan,
                     'ratio': ratio, 'ratio_low': low, 'ratio_high': high,
                     'significant': (None if n < 2 or point == ref
                                     else bool(abs(mean) > half))})
    import pandas as pd
    return pd.DataFrame(rows)


def _mcnemar(x, x_ref, same):
    """The exact McNemar test of paired pass/fail outcomes (1.0 / 0.0) of a point against
    the reference: the share difference, the discordant pairs, the p value."""
    import scipy.stats
    n = len(x)
    gained = int(np.sum((x > 0.5) & (x_ref < 0.5)))
    lost = int(np.sum((x < 0.5) & (x_ref > 0.5)))
    discordant = gained + lost
    p_value = (math.nan if same or not discordant else
               float(scipy.stats.binomtest(gained, discordant, 0.5).pvalue))
    return {'mean_difference': (gained - lost) / n if n else math.nan, 'discordant': discordant,
            'p_value': p_value,
            'significant': (None if same or n < 2 else
                            bool(discordant and p_value < 1.0 - CONFIDENCE))}


#: Quantiles of a metric's Monte Carlo distribution in sweep_quantiles.csv.
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
#: Fewest realisations per point for the quantile table and the distribution plots.
MIN_DISTRIBUTION_RUNS = 8


def point_quantiles(frame, sweep, metric, quantiles=QUANTILES):
    """Per point: the empirical quantiles of ``metric`` over its realisations (a Monte Carlo
    sea's spread: what a point's metric reads in 90 % of its seas, not only its mean), the
    count, and for a true/false metric the fraction true."""
    keys = ['point'] + list(sweep.parameters)
    if metric not in frame.columns:
        raise InputError(sweep.source, 'metrics', metric,
                         f'no such column; columns: {", ".join(map(str, frame.columns))}')
    values = frame.dropna(subset=[metric])
    if is_flag(frame, metric):
        values = values.assign(**{metric: values[metric].astype(bool)})
        grouped = values.groupby(keys, sort=True)[metric]
        stats = grouped.agg(['mean', 'count']).rename(columns={'mean': 'fraction_true'})
        return stats.reset_index()
    values = values.assign(**{metric: values[metric].astype(float)})
    grouped = values.groupby(keys, sort=True)[metric]
    table = grouped.quantile(list(quantiles)).unstack()
    table.columns = [f'q{round(100 * q):02d}' for q in table.columns]
    table['count'] = grouped.count()
    return table.reset_index()


def plot_distribution(frame, sweep, metric, out_dir):
    """PNG of each point's realisations of ``metric``: a box (quartiles, whiskers at 5 and
    95 %) and every run as a dot (``{metric}_distribution.png``)."""
    from sealab_ros.core.figures import pyplot
    plt = pyplot()
    values = frame.dropna(subset=[metric])
    groups = list(values.groupby(['point'] + list(sweep.parameters), sort=True))
    labels = [', '.join(f'{p}={v:g}' for p, v in zip(sweep.parameters, key[1:])) or 'base point'
              for key, _ in groups]
    data = [part[metric].to_numpy(float) for _, part in groups]
    counts = sorted({d.size for d in data})
    runs = f'{counts[0]}' if len(counts) == 1 else f'{counts[0]}-{counts[-1]}'
    fig, ax = plt.subplots(figsize=(7.5, 1.2 + 0.4 * len(groups)))
    y = np.arange(len(groups))[::-1]
    ax.boxplot(data, positions=y, orientation='horizontal', whis=(5, 95), showfliers=False,
               widths=0.5)
    rng = np.random.default_rng(0)      # jitter only: the dots are the runs themselves
    for yi, d in zip(y, data):
        ax.plot(d, yi + rng.uniform(-0.15, 0.15, d.size), '.', color='tab:blue', alpha=0.5,
                markersize=4)
    ax.set_yticks(y)
    ax.set_yticklabels(labels, fontsize=8)
    ax.set_xlabel(metric)
    fig.suptitle(f'{sweep.name}: {metric} over {runs} sea realisations per point (of '
                 f'{sweep.realisations})\n(box: quartiles, whiskers 5-95 %, dots: the runs)',
                 fontsize=10)
    fig.tight_layout()
    path = os.path.join(out_dir, f'{metric}_distribution.png')
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_paired(paired, sweep, metric, out_dir):
    """PNG of each point's paired difference from the reference point with its confidence
    interval (``{metric}_paired.png``), one row per point."""
    from sealab_ros.core.figures import pyplot
    plt = pyplot()
    labels = [', '.join(f'{p}={row[p]:g}' for p in sweep.parameters) or 'base point'
              for _, row in paired.iterrows()]
    ref = int(paired['reference_point'].iloc[0])
    fig, ax = plt.subplots(figsize=(7.5, 1.2 + 0.32 * len(paired)))
    y = np.arange(len(paired))[::-1]
    significant = np.array([v is True for v in paired['significant']])
    colours = np.where(significant, 'tab:red', 'tab:blue')
    for yi, (_, row), colour in zip(y, paired.iterrows(), colours):
        ax.errorbar(row['mean_difference'], yi,
                    xerr=np.nan_to_num(row.get('ci_half_width', np.nan)), fmt='o',
                    color=colour, capsize=3)
    ax.axvline(0.0, color='0.3', linewidth=0.8)
    ax.set_yticks(y)
    ax.set_yticklabels([f'{label}  (reference)' if p == ref else label
                        for label, p in zip(labels, paired['point'])], fontsize=8)
    share = 'test' in paired and paired['test'].iloc[0] == 'mcnemar'
    ax.set_xlabel(f'{metric}: point - reference, paired by seed'
                  + (' (share that passes; red: McNemar p < 0.05)' if share else ''))
    fig.suptitle(f'{sweep.name}: {metric}, paired differences\n{int(CONFIDENCE * 100)} % '
                 'interval (red: excludes 0)', fontsize=10)
    fig.tight_layout()
    path = os.path.join(out_dir, f'{metric}_paired.png')
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


#: Units of the sea_measured.<key> columns (seakeeping.measured_hs_tp; m_n over omega).
SEA_MEASURED_UNITS = {'hs': 'm', 'tp': 's', 'tz': 's', 'fp': 'Hz', 'm0': 'm^2',
                      'm2': 'm^2/s^2', 'df': 'Hz'}
#: Units of table columns by how their names end (flatten_summary names them so).
SUFFIX_UNITS = (('_ms15', 'm/s^1.5'), ('_ms2', 'm/s^2'), ('_g', 'g (9.80665 m/s^2)'),
                ('_deg', 'deg'), ('_percent_iso', '%'), ('_m', 'm'), ('_s', 's'))


def column_units(columns):
    """Column -> unit of a sweep table's columns (what the CSV's header does not say)."""
    units = {}
    for column in columns:
        base = column.rsplit('.', 1)[-1]
        if column in PARAMETERS:
            units[column] = PARAMETERS[column]
        elif column.startswith('damping_applied.'):
            units[column] = 'N s/m'
        elif column.startswith('sea_measured.'):
            units[column] = SEA_MEASURED_UNITS.get(base, '-')
        elif column.endswith('.passed'):
            units[column] = 'true/false'
        elif column.startswith(('end_stop_hits', 'contact_dry_fraction')) or column in (
                'point', 'seed'):
            units[column] = 'count' if 'hits' in column else '-'
        elif column in ('error', 'solver'):
            units[column] = 'text'
        else:
            units[column] = next((u for suffix, u in SUFFIX_UNITS if base.endswith(suffix)),
                                 '-')
    return units


def plot_sweep(frame, sweep, out_dir, metrics=None):
    """PNG per (metric, swept parameter): mean against the parameter with its confidence band;
    one line per combination of the other parameters (up to 6, else averaged over them)."""
    from sealab_ros.core.figures import pyplot
    plt = pyplot()
    import scipy.stats
    paths = []
    metrics = list(metrics or sweep.metrics)
    swept = [p for p, v in sweep.parameters.items() if len(v) > 1]
    for metric in metrics:
        if metric not in frame.columns:
            continue
        for param in swept:
            others = [p for p in sweep.parameters if p != param]
            combos = frame[others].drop_duplicates() if others else None
            fig, ax = plt.subplots(figsize=(7, 4.5))
            groups = [((), frame)]
            if others and len(combos) <= 6:
                groups = list(frame.groupby(others, sort=True))
            elif others:
                ax.set_title(f'averaged over {", ".join(others)}', fontsize=9)
            for key, part in groups:
                g = part.groupby(param, sort=True)[metric]
                stats = g.agg(['mean', 'std', 'count'])
                x = stats.index.to_numpy(float)
                dof = np.maximum(stats['count'].to_numpy() - 1, 1)
                half = (scipy.stats.t.ppf(0.5 + CONFIDENCE / 2.0, dof)
                        * stats['std'].fillna(0.0).to_numpy() / np.sqrt(stats['count']))
                key = key if isinstance(key, tuple) else (key,)
                label = ', '.join(f'{o}={v:g}' for o, v in zip(others, key)) or 'mean'
                line, = ax.plot(x, stats['mean'], marker='o', label=label)
                ax.fill_between(x, stats['mean'] - half, stats['mean'] + half,
                                color=line.get_color(), alpha=0.2)
            ax.set_xlabel(f'{param} ({PARAMETERS.get(param, "-")})')
            ax.set_ylabel(metric)
            ax.legend(fontsize=8)
            fig.suptitle(f'{sweep.name}: {metric}, {int(CONFIDENCE * 100)} % confidence band '
                         f'({sweep.realisations} realisations per point)', fontsize=10)
            fig.tight_layout()
            path = os.path.join(out_dir, f'{metric}_vs_{param}.png')
            fig.savefig(path, dpi=100)
            plt.close(fig)
            paths.append(path)
    return paths


def write_table(frame, out_dir, stem='sweep'):
    """CSV always, Parquet too when pyarrow is installed; returns the paths written."""
    os.makedirs(out_dir, exist_ok=True)
    paths = [os.path.join(out_dir, f'{stem}.csv')]
    frame.to_csv(paths[0], index=False)
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return paths
    paths.append(os.path.join(out_dir, f'{stem}.parquet'))
    frame.to_parquet(paths[1], index=False)
    return paths


# --------------------------------------------------------------------------------------------
# Optimisation


@dataclasses.dataclass
class OptimisationResult:
    parameters: dict          # best feasible parameter values
    metric: str
    value: float              # mean of the metric over the realisations there
    stroke_max_m: float       # largest |stroke| over the realisations there
    stroke_limit_m: float
    success: bool
    message: str
    history: object           # DataFrame: every evaluation


def stroke_limit(model):
    """Smallest distance from equilibrium to an end stop over the suspensions (m; inf: none)."""
    if not model.n_suspensions:
        return math.inf
    return float(min(np.min(np.abs(model.sus_lower_limit)), np.min(model.sus_upper_limit)))


def optimise(sweep, bounds=None, metric=None, stroke_fraction=None, max_evaluations=None,
             workers=None, client=None, progress=False):
    """Minimise the realisation mean of ``metric`` over suspension parameters (scipy COBYQA).

    ``bounds``: parameter -> (low, high). Constraint: the largest stroke of every realisation
    stays within ``stroke_fraction`` of the end-stop distance (so no end-stop hits). Common
    random numbers (the sweep's seeds at every evaluation) make the objective deterministic.
    Parameters not optimised keep the first value of the sweep grid (or the base scenario's;
    see :func:`optimise_fixed`).
    """
    import pandas as pd
    import scipy.optimize
    settings = dict(sweep.optimise)
    bounds = dict(bounds or settings.get('bounds') or {})
    if not bounds:
        raise InputError(sweep.source, 'optimise.parameters', None,
                         'give the parameters to optimise and their [low, high] bounds')
    metric = metric or settings.get('metric', 'rms_vertical_accel_g')
    fraction = stroke_fraction or settings.get('stroke_fraction', 0.9)
    max_evaluations = max_evaluations or settings.get('max_evaluations', 40)
    names = list(bounds)
    low = np.array([bounds[n][0] for n in names])
    high = np.array([bounds[n][1] for n in names])
    fixed = optimise_fixed(sweep, bounds)
    limit = stroke_limit(point_scenario(sweep, fixed).model())
    history = []
    cache = {}

    def evaluate(y):
        key = tuple(np.round(np.clip(y, 0.0, 1.0), 12))
        if key not in cache:
            values = low + np.array(key) * (high - low)
            point = {**fixed, **dict(zip(names, values.tolist()))}
            tasks = [(len(history), point, s) for _, _, s in sweep.tasks([point])]
            rows = run_tasks(sweep, tasks, workers=workers, client=client, progress=progress)
            frame = pd.DataFrame(rows)
            if 'error' in frame.columns and frame['error'].notna().any():
                bad = frame[frame['error'].notna()].iloc[0]
                raise InputError(sweep.source, 'optimise', point,
                                 f'a run there failed (seed {bad["seed"]}: {bad["error"]}): '
                                 'narrow the bounds to where the runs hold')
            if metric not in frame.columns:
                raise InputError(sweep.source, 'optimise.metric', metric,
                                 f'no such column; columns: {", ".join(frame.columns)}')
            cache[key] = (float(frame[metric].mean()), float(frame['stroke_max_abs_m'].max()))
            history.append({**point, metric: cache[key][0], 'stroke_max_abs_m': cache[key][1]})
        return cache[key]

    y0 = np.array([np.clip((sweep.parameters[n][0] - lo) / (hi - lo), 0.0, 1.0)
                   if n in sweep.parameters else 0.5 for n, lo, hi in zip(names, low, high)])
    constraints = []
    if math.isfinite(limit):
        constraints.append(scipy.optimize.NonlinearConstraint(
            lambda y: evaluate(y)[1], -np.inf, fraction * limit))
    result = scipy.optimize.minimize(
        lambda y: evaluate(y)[0], y0, method='COBYQA', bounds=scipy.optimize.Bounds(0.0, 1.0),
        constraints=constraints, options={'maxfev': max_evaluations, 'initial_tr_radius': 0.25})
    table = pd.DataFrame(history)
    feasible = table[table['stroke_max_abs_m'] <= fraction * limit] if math.isfinite(limit) \
        else table
    best = (feasible if len(feasible) else table).sort_values(metric).iloc[0]
    return OptimisationResult(
        parameters={n: float(best[n]) for n in names}, metric=metric, value=float(best[metric]),
        stroke_max_m=float(best['stroke_max_abs_m']), stroke_limit_m=limit,
        success=bool(result.success) and len(feasible) > 0, message=str(result.message),
        history=table)
