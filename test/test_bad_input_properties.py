"""Bad input, property-based: every case either works or is refused with InputError.

Over vessel files, scenario files, node parameter overrides and the message-handling paths of
the core (heave estimator, damper laws, wave blocks). A refusal must be the project's
InputError (its message names the source, the field, the value and what is allowed); any other
exception type is a bug, and nothing that is accepted may leave NaN or inf in a state.
"""
import copy
import math

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
import yaml

from sealab_ros.core.damper_laws import DamperState, LAWS, make_law
from sealab_ros.core.errors import InputError
from sealab_ros.core.heave_filter import HeaveEstimator, HeaveFilter, INVALID
from sealab_ros.core.model import VesselModel
from sealab_ros.core.scenario import parse_scenario, scenario_path
from sealab_ros.core.vessel_file import parse_vessel, vessel_path

SETTINGS = dict(deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
PERIOD_NS = 5_000_000

NASTY_NUMBERS = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-320, 0.0,
                                 -0.0, -1.0, 10 ** 400, -(10 ** 400), 2 ** 63])
NASTY_VALUES = st.one_of(
    NASTY_NUMBERS, st.floats(allow_nan=True, allow_infinity=True), st.integers(),
    st.booleans(), st.none(), st.text(max_size=8), st.just([]), st.just({}),
    st.lists(st.floats(allow_nan=True), max_size=5),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3))


def load_raw(path):
    with open(path) as handle:
        return yaml.safe_load(handle)


VESSEL_RAW = {name: load_raw(vessel_path(name))
              for name in ('rescue_catamaran', 'fridsma_cabin', 'sealab_three_wing')}
SCENARIO_RAW = load_raw(scenario_path('default'))


def paths_of(node, prefix=()):
    """Every path (tuple of keys and indices) into a nested dict/list, leaves and branches."""
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from paths_of(value, prefix + (key,))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from paths_of(value, prefix + (index,))


def mutate(raw, path, action, value):
    """A copy of ``raw`` with the node at ``path`` replaced, deleted or wrapped in a list."""
    raw = copy.deepcopy(raw)
    if not path:
        return value if action == 'replace' else raw
    parent = raw
    for key in path[:-1]:
        parent = parent[key]
    key = path[-1]
    if action == 'replace':
        parent[key] = value
    elif action == 'delete':
        del parent[key]
    elif action == 'wrap':
        parent[key] = [parent[key], parent[key]]   # a scalar turned into a list, wrong lengths
    return raw


@st.composite
def mutated(draw, raws):
    name = draw(st.sampled_from(sorted(raws)))
    raw = raws[name]
    paths = list(paths_of(raw))
    changes = draw(st.integers(min_value=1, max_value=3))
    for _ in range(changes):
        paths = list(paths_of(raw))
        path = draw(st.sampled_from(paths))
        raw = mutate(raw, path, draw(st.sampled_from(['replace', 'replace', 'delete', 'wrap'])),
                     draw(NASTY_VALUES))
    return raw


def finite_model(model):
    for name in ('M', 'C', 'K'):
        matrix = getattr(model, name, None)
        if matrix is not None:
            assert np.all(np.isfinite(matrix)), name


# -- files -------------------------------------------------------------------------------------

@settings(max_examples=200, **SETTINGS)
@given(mutated(VESSEL_RAW))
def test_mutated_vessel_files_work_or_are_refused(raw):
    try:
        spec = parse_vessel(raw, source='fuzz.yaml')
        model = VesselModel(spec)
    except InputError as error:
        assert str(error).startswith('fuzz.yaml')   # names the file
        return
    finite_model(model)


@settings(max_examples=150, **SETTINGS)
@given(mutated({'default': SCENARIO_RAW}))
def test_mutated_scenario_files_work_or_are_refused(raw):
    try:
        scenario = parse_scenario(raw, source='fuzz.yaml')
        model = scenario.model()
    except InputError:
        return
    assert math.isfinite(scenario.duration) and scenario.duration > 0
    assert scenario.control_every >= 1 and scenario.control_periods >= 1
    finite_model(model)


# -- node parameters ---------------------------------------------------------------------------

@pytest.fixture(scope='module')
def rclpy_context():
    """One context for the module's nodes, isolated like every DDS test (its own domain,
    localhost-only discovery): the nodes made here advertise topics too."""
    import rclpy
    from ros_test_utils import init_isolated_context, next_domain_id
    with pytest.MonkeyPatch.context() as monkeypatch:
        context = init_isolated_context(next_domain_id(), monkeypatch)
        yield context
        rclpy.try_shutdown(context=context)


PARAMETER_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-2 ** 63, 2 ** 63 - 1),
    st.booleans(), st.text(max_size=6), st.lists(st.floats(allow_nan=True), min_size=1,
                                                 max_size=4),
    st.lists(st.integers(-10, 10), min_size=1, max_size=4),
    st.lists(st.text(max_size=4), min_size=1, max_size=3))


def plant_specs():
    from sealab_ros.nodes.vessel_plant import PARAMS
    return [s for s in PARAMS if s.name != 'scenario']


def relay_specs():
    from sealab_ros.nodes.fault_relay import PARAMETERS
    return PARAMETERS


@pytest.mark.ros
@settings(max_examples=120, **SETTINGS)
@given(st.sampled_from(['plant', 'relay']), st.data())
def test_parameter_overrides_are_validated(rclpy_context, which, data):
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sealab_ros.nodes.common import declare_validated_parameters, ParameterError
    specs = plant_specs() if which == 'plant' else relay_specs()
    spec = data.draw(st.sampled_from(specs))
    value = data.draw(PARAMETER_VALUES)
    overrides = [Parameter(spec.name, value=value)]
    # Required parameters get a valid value so that the override under test is what decides.
    for other in specs:
        if other.default is None and other.name != spec.name:
            valid = {'topics': ['a'], 'types': ['Imu']}.get(other.name, 'x')
            overrides.append(Parameter(other.name, value=valid))
    node = Node('fuzz_params', context=rclpy_context, parameter_overrides=overrides)
    try:
        values = declare_validated_parameters(node, specs)
    except ParameterError as error:
        assert spec.name in str(error) or 'parameter' in str(error)
        return
    finally:
        node.destroy_node()
    for checked in specs:
        assert checked.accepts(values[checked.name]), (checked.name, values[checked.name])


# -- messages into the core --------------------------------------------------------------------

# What a sensor_msgs field can carry (float64): the node passes readings on as floats. Finite
# readings beyond 1e6 (m or m/s^2) are left to the xfail test below.
INPUT_VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True).filter(
                             lambda v: not math.isfinite(v) or abs(v) <= 1e6),
                         st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e6, -1e6]),
                         st.just(INVALID), st.floats(-20.0, 20.0))
EVENTS = st.lists(st.tuples(
    st.one_of(st.integers(0, 400).map(lambda p: p * PERIOD_NS),   # on the period grid
              st.integers(-10 ** 12, 10 ** 13)),                   # anywhere, also negative
    st.sampled_from(['cabin', 'unsprung', 'stroke']),
    INPUT_VALUES), max_size=120)


@settings(max_examples=150, **SETTINGS)
@given(EVENTS)
def test_heave_estimator_never_lets_nan_into_its_state(events):
    estimator = HeaveEstimator(HeaveFilter(PERIOD_NS * 1e-9, 0.1, 0.001, 0.5), PERIOD_NS, 2)
    for stamp_ns, name, value in events:
        try:
            estimates = estimator.add(stamp_ns, name, value)
        except InputError:
            continue
        for estimate in estimates or []:
            assert np.all(np.isfinite(estimate.x)), (stamp_ns, name, value, estimate.x)
            assert np.all(np.isfinite(estimate.P))
        assert np.all(np.isfinite(estimator.filter.x))


def test_heave_estimator_refuses_a_finite_but_absurd_stroke():
    # A stroke of 2e306 m (a garbage potentiometer message; the node checks only NaN and inf)
    # overflowed the state to inf; the estimator's fault check now resets the filter instead.
    estimator = HeaveEstimator(HeaveFilter(PERIOD_NS * 1e-9, 0.1, 0.001, 0.5), PERIOD_NS, 2)
    # Found by the property below: no IMU input at stamp 0, then the stroke alone.
    for stamp, name, reading in ((0, 'cabin', INVALID), (0, 'stroke', 2.085165453828137e+306),
                                 (PERIOD_NS, 'stroke', 0.0), (4 * PERIOD_NS, 'unsprung', INVALID)):
        try:
            estimator.add(stamp, name, reading)
        except InputError:
            pass
    assert np.all(np.isfinite(estimator.filter.x)), estimator.filter.x


def test_heave_estimator_refuses_an_int_beyond_float_range():
    # float(10 ** 400) raised OverflowError from the filter, not the InputError a caller
    # catches (only from a direct caller: a ROS message field is a float64).
    estimator = HeaveEstimator(HeaveFilter(PERIOD_NS * 1e-9, 0.1, 0.001, 0.5), PERIOD_NS, 2)
    for name in ('cabin', 'unsprung'):
        estimator.add(0, name, 9.8)
    try:
        estimator.add(0, 'stroke', 10 ** 400)
    except InputError:
        pass
    assert np.all(np.isfinite(estimator.filter.x))
    with pytest.raises(InputError, match='stroke'):
        HeaveFilter(PERIOD_NS * 1e-9, 0.1, 0.001, 0.5).step(0.0, 9.8, 9.8, 10 ** 400)
    with pytest.raises(InputError, match='f_cabin'):
        HeaveFilter(PERIOD_NS * 1e-9, 0.1, 0.001, 0.5).step(0.0, 'nine', 9.8, 0.0)


ARRAYS = st.one_of(
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=3).map(np.array),
    st.lists(st.floats(-10.0, 10.0), min_size=2, max_size=2).map(np.array),
    st.just(np.array([])), st.just(np.array([[1.0, 2.0]])),
    NASTY_NUMBERS.filter(lambda v: isinstance(v, float)).map(np.array))
# Law gains as a law_params YAML string can give them, but ints within float range (see below).
GAINS = NASTY_VALUES.filter(lambda v: not (isinstance(v, int) and abs(v) > 1e300))


@settings(max_examples=150, **SETTINGS)
@given(st.sampled_from(sorted(LAWS)), st.dictionaries(
    st.sampled_from(['c', 'c_sky', 'c_ground', 'alpha', 'c_on', 'c_off', 'gain', 'x']),
    GAINS, max_size=2), st.lists(ARRAYS, min_size=5, max_size=5))
def test_damper_laws_work_or_refuse_bad_states(law, params, arrays):
    c_min, c_max = np.array([40.0, 40.0]), np.array([600.0, 600.0])
    try:
        damper = make_law({'law': law, **params}, c_min=c_min, c_max=c_max, source='fuzz')
    except InputError:
        return
    fields = ('stroke', 'stroke_rate', 'sprung_velocity', 'unsprung_velocity',
              'sprung_acceleration')
    try:
        state = DamperState(**dict(zip(fields, arrays)))
        c = damper.command(state)
    except InputError:
        return
    assert np.all(np.isfinite(c)) and np.all(c >= c_min) and np.all(c <= c_max), c


def test_damper_state_refuses_an_int_beyond_float_range():
    # It escaped as OverflowError (a direct caller only: the controller builds float arrays
    # from message fields).
    with pytest.raises(InputError, match='stroke'):
        DamperState(stroke=[10 ** 400, 0.0], stroke_rate=[0.0, 0.0],
                    sprung_velocity=[0.0, 0.0], unsprung_velocity=[0.0, 0.0],
                    sprung_acceleration=[0.0, 0.0])


@settings(max_examples=100, **SETTINGS)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=40),
       st.lists(st.integers(-3, 30), max_size=3))
def test_malformed_wave_blocks_are_refused(data, sizes):
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from sealab_ros.nodes.topics import parse_wave_block
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(size=max(s, 0)) for s in sizes]
    msg.data = data
    try:
        t, eta, rate = parse_wave_block(msg, 6)
    except ValueError as error:   # the plant counts it 'rejected' and goes on
        assert 'wave block' in str(error)
        return
    assert np.all(np.isfinite(t)) and np.all(np.isfinite(eta)) and np.all(np.isfinite(rate))


def test_finite_but_implausible_messages_are_refused_like_nan():
    """A 1e300 is finite and poisons a state as surely as a NaN: wave blocks beyond a 100 m
    sea or with times not increasing, and values beyond common.IMPLAUSIBLE, are refused."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    from sealab_ros.nodes.common import IMPLAUSIBLE, reject_nonfinite
    from sealab_ros.nodes.topics import parse_wave_block

    def block(rows):
        msg = Float64MultiArray()
        msg.layout.dim = [MultiArrayDimension(size=len(rows)), MultiArrayDimension(size=3)]
        msg.data = [float(v) for row in rows for v in row]
        return msg
    t, eta, rate = parse_wave_block(block([[0.0, 0.1, 0.2], [0.001, 0.11, 0.2]]), 1)
    assert list(t) == [0.0, 0.001] and eta.shape == (2, 1)
    for rows, words in (([[0.0, 1e6, 0.0], [0.001, 0.0, 0.0]], 'elevation beyond 100 m'),
                        ([[0.0, 0.0, -2e3], [0.001, 0.0, 0.0]], 'rate beyond 1000 m/s'),
                        ([[9.0, 0.0, 0.0], [0.001, 0.0, 0.0]], 'increasing'),
                        ([[-0.025, 0.0, 0.0], [-0.024, 0.0, 0.0]], 'must be >= 0')):
        with pytest.raises(ValueError, match=words):
            parse_wave_block(block(rows), 1)
    bound = (IMPLAUSIBLE['acceleration'],) * 3 + (IMPLAUSIBLE['angular_rate'],) * 3

    class Counts:
        def __init__(self):
            self.n = 0

        def increment(self, counter):
            self.n += 1
    counts = Counts()
    assert reject_nonfinite([0, 0, 9.8, 0, 0, 0.1], counts, bound=bound) is not None
    assert reject_nonfinite([0, 0, 1e300, 0, 0, 0], counts, bound=bound) is None
    assert reject_nonfinite([0, 0, 9.8, 0, 0, -2e3], counts, bound=bound) is None
    assert counts.n == 2
