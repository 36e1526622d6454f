"""Scenario files, YAML and the offline CLI: a bad input is an InputError naming the file, the
field and the value, before anything runs; what used to pass silently or end in a traceback
(an input audit of 151 mutated files and options) is refused here case by case."""
import os

import numpy as np
import pytest
import yaml

from sealab_ros.cli import main
from sealab_ros.core.errors import InputError, load_yaml_text, read_yaml_file, require_range
from sealab_ros.core.scenario import load_scenario, parse_scenario, scenario_path


def shipped(name):
    with open(scenario_path(name), encoding='utf-8') as handle:
        return yaml.safe_load(handle)


def write(tmp_path, raw, name='scenario.yaml'):
    path = os.path.join(tmp_path, name)
    with open(path, 'w', encoding='utf-8') as handle:
        yaml.safe_dump(raw, handle)
    return path


def changed(scenario_name, **changes):
    raw = shipped(scenario_name)
    for key, value in changes.items():
        head, _, rest = key.partition('__')
        if rest:
            raw.setdefault(head, {})[rest] = value
        else:
            raw[key] = value
    return raw


# -- YAML and numbers ------------------------------------------------------------------------

def test_yaml_refuses_a_key_given_twice_and_keeps_merge_keys():
    with pytest.raises(InputError, match=r"duplicate key 'mass' at line 3"):
        load_yaml_text('body:\n  mass: 43.0\n  mass: 4300.0\n', 'boat.yaml')
    # A merged key that an explicit one overrides is YAML's own rule, not a duplicate.
    raw = load_yaml_text('a: &base {k: 1, c: 2}\nb:\n  <<: *base\n  c: 3\n', 'x')
    assert raw == {'a': {'k': 1, 'c': 2}, 'b': {'k': 1, 'c': 3}}
    with pytest.raises(InputError, match=r'yaml = .*line 1, column'):
        load_yaml_text('a: [1, 2', 'x')


def test_every_shipped_yaml_reads_as_safe_load_reads_it():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for folder, _, files in os.walk(os.path.join(root, 'config')):
        for name in files:
            if name.endswith(('.yaml', '.yml')):
                with open(os.path.join(folder, name), encoding='utf-8') as handle:
                    text = handle.read()
                assert load_yaml_text(text, name) == yaml.safe_load(text), name


def test_a_file_that_is_not_utf8_text_is_refused(tmp_path):
    path = tmp_path / 'binary.yaml'
    path.write_bytes(b'name: x\n\x80\x81\xfe')
    with pytest.raises(InputError, match=r"encoding = 'byte 0x80 at offset 8': a scenario file "
                                         'must be UTF-8'):
        read_yaml_file(str(path), 'binary.yaml', 'scenario file')
    assert main(['simulate', str(path)]) == 2


@pytest.mark.parametrize('value', ['43', b'43', True, False, None, [1.0], float('nan')])
def test_require_range_takes_numbers_only(value):
    with pytest.raises(InputError, match='must be a finite number'):
        require_range('f.yaml', 'mass', value, low=0.0)
    assert require_range('f.yaml', 'mass', 43, low=0.0) == 43.0
    assert require_range('f.yaml', 'mass', np.float32(4.5), low=0.0) == 4.5


# -- the scenario file alone -----------------------------------------------------------------

@pytest.mark.parametrize('scenario, changes, match', [
    ('fridsma_skyhook', {'estimator': {'filtr': 'ukf'}},
     r"estimator.filtr = 'ukf': unknown field; allowed: cabin_imu, filter"),
    ('default', {'sea__speed': 15.0}, r"sea.speed = 15.0: is the scenario's own"),
    ('default', {'sea__duration': 2.0}, r"sea.duration = 2.0: .*scenario's duration"),
    ('default', {'sea__dt': 0.01}, r"sea.dt = 0.01: .*internal_dt"),
    ('default', {'name': ['a', 'b']}, r"name = \['a', 'b'\]: must be a non-empty string"),
    ('default', {'vessel': None}, r'vessel = None: must be a non-empty string'),
    ('default', {'imus': ['platform_imu', 3]}, r'imus = .*sensor mount names'),
    ('default', {'duration': '20'}, r"duration = '20': must be a finite number"),
    ('rescue_impact_large_heave', {'sea__heading_deg': 'bow'},
     r"sea: heading_deg = 'bow': must be a finite number >= -360 and <= 360 \(deg\)"),
    ('rescue_impact_large_heave', {'sea__heading_deg': float('nan')}, r'heading_deg = nan'),
    ('rescue_impact_large_heave', {'sea__ramp_time': -3.0},
     r'sea: ramp_time = -3.0: must be a finite number >= 0 \(s\)'),
    ('default', {'measured_in': {'scenario': 'no_such_scenario'}},
     r"measured_in.scenario = 'no_such_scenario': no such scenario"),
])
def test_scenario_fields_refused_at_parse(tmp_path, scenario, changes, match):
    path = write(tmp_path, changed(scenario, **changes))
    with pytest.raises(InputError, match=match) as info:
        load_scenario(path)
    assert str(info.value).startswith(path)


# -- the scenario against its vessel: checked when the model is built ------------------------

@pytest.mark.parametrize('scenario, changes, match', [
    ('fridsma_skyhook', {'imus': ['cabin_imu', 'no_such_imu']},
     r"imus = \['no_such_imu'\]: must be sensor mounts of vessel fridsma_cabin: cabin_imu, "
     'hull_imu'),
    ('default', {'displacement': {'mounts': ['no_such_mount']}},
     r"displacement.mounts = \['no_such_mount'\]: must be IMUs of the run"),
    ('default', {'control': {'law': 'passive', 'c': 'soft'}},
     r"control: c = 'soft': must be a finite number"),
    ('default', {'control': {'law': 'passive', 'c': float('nan')}}, r'control: c = nan'),
    ('default', {'control': {'law': 'passive', 'c': -300.0}}, r'control: c = -300.0'),
    ('default', {'control': {'law': 'passive', 'c': 5000.0}},
     r'c = 5000.0: must lie in \[c_min, c_max\]'),
    ('default', {'control': {'law': 'passive', 'cc': 100}},
     r"control: cc = 100: unknown parameter of law 'passive'; allowed: c"),
    ('default', {'control': {'law': 'passive', 'c': 300, 'end_stop_guard': {'engagee': 0.9}}},
     r'control: end_stop_guard.engagee = 0.9'),
    ('default', {'control': {'law': 'skyhook_continuous', 'c_skyy': 900}},
     r"control: c_skyy = 900: unknown parameter of law 'skyhook_continuous'"),
    ('default', {'control': {'law': 'skyhok'}}, r"control: law = 'skyhok': must be one of"),
    ('default', {'estimator': {'cabin_imu': 'nowhere'}}, r"estimator.cabin_imu = 'nowhere'"),
    ('default', {'vessel_overrides': {'elements.suspension_left.stifness': 1.0}},
     r"scenario.yaml: vessel_overrides \(elements.suspension_left.stifness\) = 1.0: element "
     r"'suspension_left' has no field 'stifness' \(in .*rescue_catamaran.yaml\)"),
    ('default', {'vessel_overrides': {'bodies.platform.mass': '43'}},
     r"vessel_overrides \(bodies.platform.mass\) = '43': must be a finite number > 0"),
])
def test_scenario_references_to_its_vessel_refused_when_the_model_is_built(
        tmp_path, capsys, scenario, changes, match):
    path = write(tmp_path, changed(scenario, **changes))
    sc = load_scenario(path)
    with pytest.raises(InputError, match=match) as info:
        sc.model()
    assert str(info.value).startswith(path)
    # ... and the offline CLI says so, exit 2, before a run (nothing written).
    out = tmp_path / 'out'
    assert main(['simulate', path, '--duration', '1', '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('sealab: error: ') and 'Traceback' not in err
    assert not out.exists()


def test_every_shipped_scenario_builds_its_model_and_law():
    for name in sorted(os.listdir(os.path.dirname(scenario_path('default')))):
        sc = load_scenario(scenario_path(name[:-5]))
        model = sc.model()
        if model.n_suspensions:
            assert sc.damper_law(model).name == sc.control['law']


# -- the offline CLI's options ---------------------------------------------------------------

@pytest.mark.parametrize('verb', ['simulate', 'run', 'measured-in'])
@pytest.mark.parametrize('value', ['nan', 'inf', '0', '-1'])
def test_duration_must_be_a_positive_number(capsys, verb, value):
    assert main([verb, 'default', '--duration', value]) == 2
    err = capsys.readouterr().err
    assert f'--duration: seconds = {float(value)!r}: must be a finite number of seconds > 0' \
        in err, err


def test_simulate_duration_shorter_than_two_steps_and_out_on_a_file_are_refused_first(
        tmp_path, capsys):
    assert main(['simulate', 'default', '--duration', '1e-6', '--out', str(tmp_path)]) == 2
    assert 'must span at least two internal steps' in capsys.readouterr().err
    afile = tmp_path / 'afile'
    afile.write_text('keep me')
    assert main(['simulate', 'default', '--duration', '1', '--out', str(afile)]) == 2
    err = capsys.readouterr().err
    assert "--out: folder = '" in err and 'is a file' in err
    assert afile.read_text() == 'keep me'
    assert main(['run', 'default', '--duration', '1', '--out', str(afile)]) == 2
    assert 'is a file' in capsys.readouterr().err


def test_simulate_passive_takes_per_damper_settings_and_runs_a_guard_closed_loop(
        tmp_path, capsys):
    """``c`` may be one value per damper, as the controller node takes it; a passive law with an
    end-stop guard is a law to run (closed loop, as the graph's controller runs it), not a
    constant to drop the guard from."""
    raw = changed('default', control={'law': 'passive', 'c': [300.0, 250.0]})
    assert main(['simulate', write(tmp_path, raw), '--duration', '2',
                 '--out', str(tmp_path / 'list')]) == 0
    assert 'closed loop' not in capsys.readouterr().out
    raw['control'] = {'law': 'passive', 'c': 300.0, 'end_stop_guard': {'engage': 0.9}}
    assert main(['simulate', write(tmp_path, raw, 'guard.yaml'), '--duration', '2',
                 '--out', str(tmp_path / 'guard')]) == 0
    assert 'law passive from the state estimate, closed loop' in capsys.readouterr().out


def test_parse_scenario_of_a_mapping_checks_the_same(tmp_path):
    raw = changed('default', estimator={'filter': 'ukf', 'gain': 2})
    with pytest.raises(InputError, match=r'scenario: estimator.gain = 2: unknown field'):
        parse_scenario(raw)
