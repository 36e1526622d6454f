"""Bad sweep input is refused before any run, naming the file (or option), the field, the value
and what is allowed: sweep files (batch.parse_sweep), the batch entry points and
``sealab sweep``'s options (exit 2, no "N points x M realisations" line)."""
import os

import pytest
import yaml

from sealab_ros import cli
from sealab_ros.core import batch
from sealab_ros.core.errors import InputError

# Short, coarse-stepped records of the default scenario (rescue catamaran, passive dampers of
# 40-600 N s/m, bow JONSWAP sea).
SHORT = {'scenario': 'default', 'duration': 19.995, 'internal_dt': 0.005, 'ramp_time': 2.0}
SKYHOOK = {'law': 'skyhook_continuous', 'c_sky': 500.0}


def write_sweep(tmp_path, **fields):
    path = os.path.join(str(tmp_path), 'sweep.yaml')
    with open(path, 'w') as handle:
        yaml.safe_dump({**SHORT, **fields}, handle)
    return path


def refused(raw):
    with pytest.raises(InputError) as info:
        batch.parse_sweep({**SHORT, **raw}, source='bad.yaml')
    return info.value


@pytest.mark.parametrize('raw, field, value, words', [
    # 3. metric names: a typo, none at all
    ({'metrics': ['rms_vertical_acel_g']}, 'metrics[0]', 'rms_vertical_acel_g',
     ['unknown metric', 'did you mean rms_vertical_accel_g?', 'msi_percent_iso']),
    ({'metrics': []}, 'metrics', [], ['non-empty list']),
    ({'optimise': {'parameters': {'suspension_stiffness': [1500.0, 9000.0]},
                   'metric': 'rms_accel'}}, 'optimise.metric', 'rms_accel', ['unknown metric']),
    # 4. damping_ratio_mass is checked even when damping_ratio is not swept
    ({'damping_ratio_mass': -5}, 'damping_ratio_mass', -5, ['> 0 (kg)']),
    ({'damping_ratio_mass': 0.0, 'parameters': {'hs': [0.1]}}, 'damping_ratio_mass', 0.0,
     ['> 0 (kg)']),
    # 5. optimise names are checked against the law as the grid's are
    ({'optimise': {'parameters': {'control.c_skyy': [0.0, 100.0]}}},
     'optimise.parameters.control.c_skyy', [0.0, 100.0],
     ['not a parameter optimise can vary', "law 'passive'", 'control.c']),
    ({'control': SKYHOOK, 'optimise': {'parameters': {'control.c_skyy': [0.0, 100.0]}}},
     'optimise.parameters.control.c_skyy', [0.0, 100.0], ['control.c_sky', 'skyhook']),
    ({'optimise': {'parameters': {'speed': [0.0, 5.0]}}}, 'optimise.parameters.speed',
     [0.0, 5.0], ['not a parameter optimise can vary']),
    # 6. grid values, with the parameter's own name
    ({'parameters': {'suspension_stiffness': [3000.0, -100.0]}},
     'parameters.suspension_stiffness', -100.0, ['>= 0 (N/m)']),
    ({'parameters': {'suspension_damping': [-5.0]}}, 'parameters.suspension_damping', -5.0,
     ['>= 0 (N s/m)']),
    ({'parameters': {'suspension_damping': [300.0, 1000.0]}}, 'parameters.suspension_damping',
     1000.0, ['damping_max', 'rescue_catamaran']),           # the vessel's damper range
    ({'parameters': {'damping_ratio': [0.0, 0.5]}}, 'parameters.damping_ratio', 0.0, ['> 0']),
    ({'parameters': {'damping_ratio': {'start': -0.5, 'stop': 0.5, 'num': 3}}},
     'parameters.damping_ratio', -0.5, ['> 0']),
    # each value alone is in the damper's range at the base stiffness; 0.8 at 9000 N/m is not
    ({'parameters': {'suspension_stiffness': [3000.0, 9000.0], 'damping_ratio': [0.3, 0.8]}},
     'parameters.damping_ratio', 0.8, ['damping_max']),
    ({'parameters': {'hs': [0.1, -0.1]}}, 'parameters.hs', -0.1, ['> 0 (m)']),
    ({'parameters': {'tp': [0.0]}}, 'parameters.tp', 0.0, ['> 0 (s)']),
    ({'parameters': {'speed': [-1.0]}}, 'parameters.speed', -1.0, ['>= 0 (m/s)']),
    ({'parameters': {'speed': [300.0]}}, 'parameters.speed', 300.0, ['<= 200']),
    ({'control': SKYHOOK, 'parameters': {'control.c_sky': [200.0, -1.0]}},
     'parameters.control.c_sky', -1.0, ['>= 0']),
    ({'control': {'law': 'passive', 'c': 300.0}, 'parameters': {'control.c': [5000.0]}},
     'parameters.control.c', 5000.0, ['c_min, c_max']),
    # 6. optimise bounds: order, the parameter's range, the vessel's range
    ({'optimise': {'parameters': {'suspension_damping': [100.0, 0.0]}}},
     'optimise.parameters.suspension_damping', [100.0, 0.0], ['low < high']),
    ({'optimise': {'parameters': {'suspension_stiffness': [-10.0, 100.0]}}},
     'optimise.parameters.suspension_stiffness[0]', -10.0, ['>= 0 (N/m)']),
    ({'optimise': {'parameters': {'damping_ratio': [0.0, 0.5]}}},
     'optimise.parameters.damping_ratio[0]', 0.0, ['> 0']),
    ({'optimise': {'parameters': {'suspension_damping': [0.0, 100.0]}}},
     'optimise.parameters.suspension_damping[0]', 0.0, ['damping_min']),
    ({'control': SKYHOOK, 'optimise': {'parameters': {'control.c_sky': [-5.0, 100.0]}}},
     'optimise.parameters.control.c_sky[0]', -5.0, ['>= 0']),
    ({'optimise': {'parameters': {'damping_ratio': [0.2, 0.5],
                                  'suspension_damping': [40.0, 600.0]}}},
     'optimise.parameters.damping_ratio', [0.2, 0.5], ['not both']),
])
def test_bad_sweep_values_are_refused_at_parse_time(raw, field, value, words):
    error = refused(raw)
    assert (error.source, error.field, error.value) == ('bad.yaml', field, value)
    message = str(error)
    assert message.startswith(f'bad.yaml: {field} = {value!r}: ')
    for word in words:
        assert word in message


def test_a_bad_gain_of_the_base_law_is_refused_at_parse_time():
    with pytest.raises(InputError, match=r'^bad\.yaml: .*c_sky = -5\.0.*>= 0'):
        batch.parse_sweep({**SHORT, 'control': {**SKYHOOK, 'c_sky': -5.0}}, source='bad.yaml')


def test_good_sweeps_still_parse():
    sweep = batch.parse_sweep({**SHORT, 'damping_ratio_mass': 13.34, 'metrics': [
        'rms_vertical_accel_g', 'strokes.suspension_left.max_abs_m'],
        'parameters': {'suspension_stiffness': [3000.0, 6000.0], 'damping_ratio': [0.3, 0.9]},
        'optimise': {'parameters': {'suspension_stiffness': [1500.0, 9000.0]},
                     'metric': 'stroke_rms_max_m'}}, source='good.yaml')
    assert sweep.damping_ratio_mass == 13.34
    assert sweep.optimise['bounds'] == {'suspension_stiffness': (1500.0, 9000.0)}
    gains = batch.parse_sweep({**SHORT, 'control': SKYHOOK,
                               'optimise': {'parameters': {'control.c_sky': [0.0, 2000.0]}}},
                              source='gains.yaml')
    assert gains.optimise['bounds'] == {'control.c_sky': (0.0, 2000.0)}


def test_shipped_sweep_optimises_the_damping_it_names():
    """rescue_stiffness_damping grids damping_ratio and optimises suspension_damping: the
    optimiser's damping is not overridden by the grid's first damping ratio."""
    sweep = batch.load_sweep('rescue_stiffness_damping')
    bounds = sweep.optimise['bounds']
    assert set(bounds) == {'suspension_stiffness', 'suspension_damping'}
    fixed = batch.optimise_fixed(sweep, bounds)
    assert fixed == {'hs': 0.1}
    model = batch.point_scenario(sweep, {**fixed, 'suspension_stiffness': 4500.0,
                                         'suspension_damping': 123.0}).model()
    assert model.sus_c.tolist() == [123.0, 123.0]


def test_metric_columns_are_the_columns_of_a_run():
    sweep = batch.parse_sweep({'scenario': 'default', 'duration': 39.99, 'internal_dt': 0.01,
                               'output_rate': 20.0, 'control_rate': 20.0, 'ramp_time': 2.0,
                               'parameters': {'hs': [0.06], 'tp': [1.5]}}, source='columns')
    row, = batch.run_task(sweep, 0, sweep.points()[0], sweep.seeds())
    model = batch.point_scenario(sweep, {}).model()
    metrics = set(row) - {'point', 'seed', 'hs', 'tp', 'solver'}
    assert metrics == set(batch.metric_columns(model))


@pytest.mark.parametrize('workers', [0, -2, 1.5, True])
def test_run_tasks_and_make_client_refuse_worker_counts_below_one(workers):
    sweep = batch.parse_sweep(SHORT, source='workers')
    with pytest.raises(InputError, match=r'workers = .*integer >= 1'):
        batch.run_tasks(sweep, sweep.tasks(), workers=workers, progress=False)
    with pytest.raises(InputError, match=r'local_workers = .*integer >= 1'):
        batch.make_client(local_workers=workers)


def run_cli(capsys, *argv):
    code = cli.main(['sweep', *argv, '--no-progress'])
    out, err = capsys.readouterr()
    assert 'points x' not in out          # refused before the run
    return code, err


@pytest.mark.parametrize('options, words', [
    (['--workers', '-2'], ['--workers: processes = -2', 'integer >= 1', 'all cores']),
    (['--workers', '0'], ['--workers: processes = 0', 'integer >= 1']),
    (['--local-cluster', '0'], ['--local-cluster: workers = 0', 'integer >= 1']),
    (['--realisations', '0'], ['--realisations: realisations = 0', 'integer >= 1']),
    (['--duration', '0'], ['--duration: seconds = 0.0', '> 0']),
    (['--scheduler', ' '], ['--scheduler: address', 'dask scheduler']),
    (['--optimise'], ['sweep.yaml: optimise = None', 'is required by --optimise']),
])
def test_cli_refuses_bad_options(tmp_path, capsys, options, words):
    path = write_sweep(tmp_path, parameters={'hs': [0.06]})
    code, err = run_cli(capsys, path, '--out', str(tmp_path / 'out'), *options)
    assert code == 2
    assert err.startswith('sealab: error: ') and 'Traceback' not in err
    for word in words:
        assert word in err
    if options[0] != '--optimise':
        assert path not in err            # the option, not the sweep file, is at fault


@pytest.mark.parametrize('out', ['file', os.path.join('file', 'below')])
def test_cli_refuses_an_out_folder_that_is_a_file(tmp_path, capsys, out):
    path = write_sweep(tmp_path, parameters={'hs': [0.06]})
    (tmp_path / 'file').write_text('not a folder')
    code, err = run_cli(capsys, path, '--out', str(tmp_path / out))
    assert code == 2
    assert f"--out: folder = '{tmp_path / out}'" in err
    assert ('is a file' if out == 'file' else 'cannot be made') in err


@pytest.mark.parametrize('fields, words', [
    ({'metrics': ['rms_vertical_acel_g']}, ['metrics[0]', 'unknown metric']),
    ({'metrics': []}, ['metrics = []']),
    ({'damping_ratio_mass': -5}, ['damping_ratio_mass = -5']),
    ({'optimise': {'parameters': {'control.c_skyy': [0, 100]}}},
     ['optimise.parameters.control.c_skyy', "law 'passive'"]),
    ({'parameters': {'suspension_stiffness': [-100.0]}},
     ['parameters.suspension_stiffness = -100.0']),
])
def test_cli_refuses_bad_sweep_files(tmp_path, capsys, fields, words):
    path = write_sweep(tmp_path, **fields)
    out = tmp_path / 'out'
    code, err = run_cli(capsys, path, '--out', str(out), '--optimise')
    assert code == 2
    assert err.startswith(f'sealab: error: {path}: ')
    for word in words:
        assert word in err
    assert not out.exists()               # nothing made either
