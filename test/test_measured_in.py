"""Measured pontoon motion in, platform motion out (paper 002, 3.2.3), and the stamped stream.

The MAE figure of the issue: the rescue catamaran's pontoon in the 0.8 Hz, 0.25 m large-heave
impact case (section 4: the pontoon heave prescribed), 16 g MEMS preset at the graph's IMU rate
(the control rate) and seeds, the displacement compared with the prescribed one over the
interior with its one unobservable constant removed (see README, "Displacement estimate").
"""

import numpy as np
import pytest

from sealab_ros.core import measured_in as mi
from sealab_ros.core.displacement import StreamingDisplacement, accel_to_displacement
from sealab_ros.core.displacement_stream import StampedDisplacement
from sealab_ros.core.errors import InputError
from sealab_ros.core.model import build_model
from sealab_ros.core.scenario import load_scenario

IMPACT_HZ = 0.8
PAPER_HEAVE_MAE_M = 0.01      # paper 002, 3.2.3: model against measurement, heave
FS = 200.0
PERIOD_NS = 5_000_000


def fit_sinusoid(t, y, freq_hz):
    w = 2 * np.pi * freq_hz
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    a, b = np.linalg.lstsq(basis, y, rcond=None)[0][:2]
    return float(np.hypot(a, b)), float(np.arctan2(b, a))


# ----------------------------------------------------------------------------- drive rows
def test_drive_blocks_and_record_share_their_boundary_rows_exactly():
    rng = np.random.default_rng(1)
    x, v = rng.normal(size=(7, 2)), rng.normal(size=(7, 2))
    u, ud = mi.drive_record(x, v, 5)
    assert u.shape == (31, 2)
    np.testing.assert_array_equal(u[::5], x)          # samples come back bit for bit
    np.testing.assert_array_equal(ud[::5], v)
    for p in range(6):                                 # what the plant builds period by period
        bu, bud = mi.drive_block(x[p], v[p], x[p + 1], v[p + 1], 5)
        assert np.array_equal(bu, u[5 * p:5 * p + 6]) and np.array_equal(bud, ud[5 * p:5 * p + 6])
    np.testing.assert_allclose(u[2], 0.6 * x[0] + 0.4 * x[1], rtol=0, atol=1e-15)


@pytest.mark.parametrize('call, field', [
    (lambda: mi.drive_block([0.0], [0.0], [1.0], [0.0], 0), 'steps'),
    (lambda: mi.drive_block([0.0, 1.0], [0.0], [1.0], [0.0], 5), 'drive samples'),
    (lambda: mi.drive_record(np.zeros((1, 2)), np.zeros((1, 2)), 5), 'drive samples'),
    (lambda: mi.drive_record(np.r_[0.0, np.nan], np.zeros(2), 5), 'drive samples'),
    (lambda: mi.error_stats([], []), 'error window'),
])
def test_drive_bad_input_refused(call, field):
    with pytest.raises(InputError) as info:
        call()
    assert field in str(info.value)


def test_driven_model_is_the_shipped_driven_variant():
    free = build_model('rescue_catamaran:optimum_damping')
    derived = mi.driven_model(free)
    shipped = build_model('rescue_catamaran:driven_pontoons', overrides={
        'elements.suspension_left.damping': 221.0, 'elements.suspension_right.damping': 221.0})
    assert derived.input_labels == shipped.input_labels
    assert derived.input_labels[-2:] == ['driven:pontoon_left.heave', 'driven:pontoon_right.heave']
    for name in ('M', 'K', 'C', 'E_u', 'E_v'):
        np.testing.assert_allclose(getattr(derived, name), getattr(shipped, name), rtol=1e-12,
                                   atol=1e-9, err_msg=name)
    with pytest.raises(InputError) as info:
        mi.driven_model(free, ('platform',))           # heave and roll: one signal cannot drive it
    assert 'bodies.platform.dofs' in str(info.value) and 'roll' in str(info.value)


# ----------------------------------------------------------------------------- the figure
@pytest.fixture(scope='module')
def impact():
    scenario = load_scenario('rescue_impact_large_heave')
    truth, model = mi.impact_truth(scenario)
    accel = mi.measure(truth, scenario, model)          # mems_16g, the graph's seeds and rate
    return scenario, truth, model, accel


def test_impact_pontoon_displacement_mae_below_paper_value(impact):
    scenario, truth, model, accel = impact
    assert scenario.imu_preset == 'mems_16g' and scenario.control_rate == FS
    assert np.max(np.abs(truth.displacement)) == pytest.approx(0.25, rel=1e-3)
    keep = (truth.t >= mi.DEFAULT_EDGE_S) & (truth.t <= truth.t[-1] - mi.DEFAULT_EDGE_S)
    by_reference = {}
    for reference in ('start', 'mean'):
        x, _ = mi.reconstruct(truth.t, accel, reference)
        by_reference[reference] = [mi.error_stats(x[keep, j], truth.displacement[keep, j])
                                   for j in range(2)]
    for start, mean in zip(by_reference['start'], by_reference['mean']):
        # The figure: below the paper's 0.01 m and the same for either reference, because
        # the reference only moves the one constant accelerations cannot observe.
        assert mean.mae_centred < PAPER_HEAVE_MAE_M
        assert start.mae_centred == pytest.approx(mean.mae_centred, abs=1e-9)
        # The paper's exact steps keep a start-transient constant (a few mm here, where the
        # record starts at rest); it adds to their raw MAE.
        assert abs(start.offset) > 10 * abs(mean.offset)
        assert start.mae > mean.mae
        assert mean.mae_centred > 1e-3      # the sensor shows (its causal anti-alias lag)
    x, _ = mi.reconstruct(truth.t, accel, 'mean')
    for j in range(2):
        amp, phase = fit_sinusoid(truth.t[keep], x[keep, j], IMPACT_HZ)
        amp0, phase0 = fit_sinusoid(truth.t[keep], truth.displacement[keep, j], IMPACT_HZ)
        assert abs(amp / amp0 - 1.0) < 0.02
        assert abs(np.degrees(np.angle(np.exp(1j * (phase - phase0))))) < 2.0


def test_impact_measured_in_platform_against_true_in(impact):
    scenario, truth, model, accel = impact
    driven = mi.driven_model(model)
    assert driven is model                             # impact_truth drives the pontoons
    x, v = mi.reconstruct(truth.t, accel, 'mean')
    recon = mi.run_driven(scenario, driven, x, v)
    keep = (truth.t >= 10.0) & (truth.t <= truth.t[-1] - 10.0)
    heave = mi.error_stats(recon.dof('platform.heave')[keep],
                           truth.platform['platform.heave'][keep])
    roll = mi.error_stats(recon.dof('platform.roll')[keep], truth.platform['platform.roll'][keep])
    assert heave.mae < PAPER_HEAVE_MAE_M
    assert np.degrees(roll.mae) < 1.12                # paper: roll MAE 1.12 deg
    assert heave.mae > 1e-3                           # the reconstruction error carries over


def write_graph_bag(path, scenario, truth, accel):
    """A bag as a graph run records it: imu/<mount> (measured) and plant/<body>/odom (truth)."""
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import Imu
    from sealab_ros.bag.writer import BagWriter
    from sealab_ros.nodes import topics
    bodies = {'platform': truth.platform['platform.heave'],
              **{b: truth.displacement[:, j] for j, b in enumerate(truth.bodies)}}
    with BagWriter(path, run_info={'scenario': scenario.text}) as bag:
        for i, t in enumerate(truth.t):
            stamp = topics.to_stamp(t)
            log_time = int(round(t * 1e9))
            for j, mount in enumerate(truth.mounts):
                imu = Imu()
                imu.header.stamp = stamp
                imu.linear_acceleration.z = float(accel[i, j])
                bag.write_message(f'/imu/{mount}', imu, log_time)
            for body, z in bodies.items():
                odom = Odometry()
                odom.header.stamp = stamp
                odom.pose.pose.position.z = float(z[i])
                roll = truth.platform['platform.roll'][i] if body == 'platform' else 0.0
                o = odom.pose.pose.orientation
                o.x, o.y, o.z, o.w = topics.quaternion_from_roll_pitch(float(roll), 0.0)
                bag.write_message(f'/plant/{body}/odom', odom, log_time)


def test_simulated_truth_true_motion_in_and_bag_path(tmp_path):
    # Free pontoons in the default sea as the "measurement": with the true pontoon heave in,
    # the driven model gives back the truth platform (only the hold between samples differs);
    # with the reconstructed heave in, the pipeline's loss shows.
    from sealab_ros.bag.reader import open_bag
    scenario = load_scenario('default')
    report = mi.validate(scenario, edge_s=5.0)
    assert report.source == 'simulate' and report.driven_vessel == 'rescue_catamaran:driven'
    floor = report.platform_true_in
    assert floor['platform.heave'].mae < 1e-5 and floor['platform.roll'].mae < 1e-5
    assert report.platform['platform.heave'].mae > 100 * floor['platform.heave'].mae
    assert set(report.displacement) == {'pontoon_left_imu', 'pontoon_right_imu'}
    text = '\n'.join(mi.format_report(report))
    assert 'platform.heave (reconstructed in)' in text and 'centred MAE' in text
    # The same measurement as a recorded run: the bag path gives the same figures.
    truth, model = mi.simulated_truth(scenario)
    accel = mi.measure(truth, scenario, model)
    path = str(tmp_path / 'run.mcap')
    write_graph_bag(path, scenario, truth, accel)
    from_bag = mi.validate(scenario, bag=open_bag(path), edge_s=5.0)
    assert from_bag.source == 'bag' and from_bag.platform_true_in == {}
    for table in ('displacement', 'platform'):
        for key, stats in getattr(report, table).items():
            assert getattr(from_bag, table)[key].mae == pytest.approx(stats.mae, rel=1e-9), key


def test_validate_refuses_bad_choices():
    scenario = load_scenario('default')
    with pytest.raises(InputError, match='source'):
        mi.validate(scenario, source='tank')
    with pytest.raises(InputError, match="sea.type"):
        mi.validate(scenario, source='impact')
    with pytest.raises(InputError, match='reference'):
        mi.reconstruct(np.arange(100) / FS, np.zeros((100, 1)), 'end')
    with pytest.raises(InputError, match='bag'):
        mi.validate(scenario, source='bag')


# ----------------------------------------------------------------------------- stamped stream
def heave_accel(n, fs=FS):
    t = np.arange(n) / fs
    return 9.80665 - (2 * np.pi * IMPACT_HZ) ** 2 * 0.25 * np.sin(2 * np.pi * IMPACT_HZ * t)


def feed(stream, stamps, values):
    outs, verdicts = [], []
    for stamp, value in zip(stamps, values):
        verdict, out = stream.push(int(stamp), value)
        verdicts.append(verdict)
        outs.append(out)
    outs.append(stream.flush())
    return (verdicts, np.concatenate([o.stamps_ns for o in outs]),
            np.concatenate([o.displacement for o in outs]))


def test_stamped_stream_equals_core_stream_and_refuses_bad_samples():
    n = 1600
    a = heave_accel(n)
    stamps = list(np.arange(n) * PERIOD_NS)
    values = list(a)
    # Bad samples spliced in after sample 900: none may change the output.
    k = 901
    stamps[k:k] = [stamps[k - 1], stamps[k - 3], stamps[k - 1] + PERIOD_NS // 2, stamps[k],
                   stamps[k], stamps[k]]
    values[k:k] = [1e3, 1e3, 1e3, np.nan, 1e300, -2e4]
    stream = StampedDisplacement(FS, window_s=4.0, hop_s=0.5)
    verdicts, out_stamps, x = feed(stream, stamps, values)
    assert verdicts[k:k + 6] == ['out_of_order', 'out_of_order', 'off_grid', 'nonfinite',
                                 'out_of_range', 'out_of_range']
    assert stream.counts['accepted'] == n and stream.counts['segments'] == 1
    core = StreamingDisplacement(FS, window_s=4.0, hop_s=0.5)
    ref = np.concatenate([core.process(a).displacement, core.flush().displacement])
    np.testing.assert_array_equal(out_stamps, np.arange(n) * PERIOD_NS)
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-12)   # running sums in other blocks
    assert stream.latency_s == pytest.approx(core.latency_s) == pytest.approx(2.25)


def test_stamped_stream_gap_starts_a_new_segment():
    n = 1200
    a = heave_accel(n)
    stamps = np.arange(n) * PERIOD_NS
    stamps[700:] += 3 * PERIOD_NS                    # three samples lost before sample 700
    stream = StampedDisplacement(FS, window_s=4.0, hop_s=0.5)
    verdicts, out_stamps, x = feed(stream, stamps, a)
    assert verdicts[700] == 'gap' and verdicts.count('gap') == 1
    assert stream.counts['segments'] == 2
    np.testing.assert_array_equal(out_stamps, stamps)
    first, _ = accel_to_displacement(np.arange(700) / FS, a[:700])
    second, _ = accel_to_displacement(np.arange(500) / FS, a[700:])
    # Each segment is its own record (window longer than the rest: offline exactly).
    np.testing.assert_allclose(x[:700], first, atol=1e-4)
    np.testing.assert_allclose(x[700:], second, atol=1e-12)
    assert x[700] == 0.0


def test_stamped_stream_drops_a_segment_too_short_to_filter():
    stream = StampedDisplacement(FS, window_s=4.0, hop_s=0.5)
    stamps = [0, PERIOD_NS, 2 * PERIOD_NS, 100 * PERIOD_NS]
    verdicts, out_stamps, _ = feed(stream, stamps, heave_accel(4))
    assert verdicts == ['accepted', 'accepted', 'accepted', 'gap']
    assert stream.counts['dropped'] == 4 and out_stamps.size == 0
    with pytest.raises(InputError, match='stamp_ns'):
        stream.push(1.5, 0.0)


# ----------------------------------------------------------------------------- graph wiring
def _arg(spec, key):
    args = list(spec.ros_args)
    for flag, value in zip(args, args[1:]):
        if flag in ('-p', '-r') and value.startswith(f'{key}:='):
            return value.split(':=', 1)[1]
    return None


def test_measured_in_graph_wiring():
    from sealab_ros.graph import graph_nodes
    scenario, model, specs = graph_nodes('rescue_measured_in', bag='/tmp/unused.mcap')
    by_name = {s.name: s for s in specs}
    plant, truth_plant = by_name['vessel_plant'], by_name['truth_vessel_plant']
    assert plant.finishes and not truth_plant.finishes and not truth_plant.required
    assert _arg(truth_plant, '__ns') == '/truth'
    assert float(_arg(truth_plant, 'duration')) == pytest.approx(scenario.duration + 0.005)
    assert _arg(truth_plant, 'wait_for_subscribers') == 'true'       # recorded from t = 0
    estimator = by_name['truth_displacement_estimator']
    assert _arg(estimator, '__ns') == '/truth'
    assert _arg(estimator, 'estimate/displacement') == '/plant/drive'
    assert _arg(estimator, 'mounts') == "['pontoon_left_imu', 'pontoon_right_imu']"
    assert _arg(estimator, 'names') == "['pontoon_left.heave', 'pontoon_right.heave']"
    assert float(_arg(estimator, 'duration')) == float(_arg(truth_plant, 'duration'))
    assert 'displacement_estimator' not in by_name                    # none in the driven graph
    assert specs[-1].name == 'bag_recorder'


def test_displacement_section_adds_an_estimator_and_bad_sections_are_refused(tmp_path):
    import yaml
    from sealab_ros.core.scenario import parse_scenario, scenario_path
    from sealab_ros.graph import graph_nodes
    with open(scenario_path('default')) as handle:
        raw = yaml.safe_load(handle)
    raw['displacement'] = {'mounts': ['pontoon_left_imu']}
    path = tmp_path / 'with_estimator.yaml'
    path.write_text(yaml.safe_dump(raw))
    _, _, specs = graph_nodes(str(path))
    estimator = [s for s in specs if s.name == 'displacement_estimator']
    assert len(estimator) == 1 and _arg(estimator[0], 'mounts') == "['pontoon_left_imu']"
    assert _arg(estimator[0], 'estimate/displacement') is None          # not remapped
    for section, field in ((['pontoon_left_imu'], 'displacement'),
                           ({'mounts': []}, 'displacement.mounts'),
                           ({'mounts': ['a', 'b'], 'names': ['x']}, 'displacement.names'),
                           ({'mounts': ['a'], 'window': 3}, 'displacement.window')):
        with pytest.raises(InputError) as info:
            parse_scenario({**raw, 'displacement': section})
        assert field in str(info.value)
    with pytest.raises(InputError, match='measured_in.namespace'):
        parse_scenario({**raw, 'measured_in': {'scenario': 'default', 'namespace': '1bad'}})
    with pytest.raises(InputError, match='needs a vessel with driven heave dofs'):
        path.write_text(yaml.safe_dump({**raw, 'measured_in': {'scenario': 'default'}}))
        graph_nodes(str(path))
