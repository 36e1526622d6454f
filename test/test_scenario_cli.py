"""Scenario files and the offline `sealab simulate` main job."""
import json
import os

import pytest
import yaml

from sealab_ros.cli import main
from sealab_ros.core.errors import InputError
from sealab_ros.core.scenario import load_scenario, sea_record, scenario_path


def write_scenario(tmp_path, **changes):
    with open(scenario_path('default')) as handle:
        raw = yaml.safe_load(handle)
    for key, value in changes.items():
        if key == 'sea':
            raw['sea'].update(value)
        else:
            raw[key] = value
    path = os.path.join(tmp_path, 'scenario.yaml')
    with open(path, 'w') as handle:
        yaml.safe_dump(raw, handle)
    return path


@pytest.mark.parametrize('field, value', [('hs', 0.0), ('hs', -1.0), ('tp', 0.0),
                                          ('tp', -2.5)])
def test_bad_sea_refused_naming_file_field_value(tmp_path, field, value):
    path = write_scenario(tmp_path, sea={field: value})
    with pytest.raises(InputError) as info:
        load_scenario(path)
    message = str(info.value)
    assert path in message and field in message and repr(value) in message


def test_bad_run_settings_refused(tmp_path):
    with pytest.raises(InputError, match='duration'):
        load_scenario(write_scenario(tmp_path, duration=-5))
    with pytest.raises(InputError, match='output_rate'):
        load_scenario(write_scenario(tmp_path, output_rate=300.0))
    with pytest.raises(InputError, match='time_mode'):
        load_scenario(write_scenario(tmp_path, time_mode='warp'))
    with pytest.raises(InputError, match='unknown field'):
        load_scenario(write_scenario(tmp_path, sea={'colour': 'blue'}))


def test_same_seed_same_sea(tmp_path):
    scenario = load_scenario(write_scenario(tmp_path, duration=5.0))
    model = scenario.model()
    t1, u1, _, _ = sea_record(scenario, model)
    t2, u2, _, _ = sea_record(scenario, model)
    assert (u1 == u2).all()
    other = load_scenario(write_scenario(tmp_path, duration=5.0, seed=2))
    assert not (sea_record(other, model)[1] == u1).all()


def test_main_job_runs_and_writes_report(tmp_path, capsys):
    out = os.path.join(tmp_path, 'run')
    assert main(['simulate', 'default', '--duration', '12', '--out', out]) == 0
    printed = capsys.readouterr().out
    assert 'RMS cabin vertical acceleration' in printed and 'NORDFORSK' in printed
    assert os.path.getsize(os.path.join(out, 'time_histories.png')) > 10_000
    with open(os.path.join(out, 'summary.json')) as handle:
        summary = json.load(handle)
    assert summary['rms_vertical_accel_g'] > 0.0
    assert summary['vessel'] == 'rescue_catamaran'


def test_simulate_runs_a_semi_active_law_from_the_estimate(tmp_path, capsys):
    """A scenario with a semi-active law runs offline as the graph runs it (the law on the
    state filter's estimate, through the dampers' lag): the skyhook cabin of fridsma_skyhook
    against the passive one of fridsma_regular_head (bench_control: -36.6 % over 15 s)."""
    rms = {}
    for name in ('fridsma_regular_head', 'fridsma_skyhook'):
        out = os.path.join(tmp_path, name)
        assert main(['simulate', name, '--duration', '10', '--out', out]) == 0
        with open(os.path.join(out, 'summary.json')) as handle:
            rms[name] = json.load(handle)['rms_vertical_accel_g']
    assert 'from the state estimate' in capsys.readouterr().out
    cut = 1.0 - rms['fridsma_skyhook'] / rms['fridsma_regular_head']
    print(f'\nskyhook from the estimate, 10 s: RMS cabin vertical acceleration '
          f'{rms["fridsma_regular_head"]:.4f} -> {rms["fridsma_skyhook"]:.4f} g '
          f'({100 * cut:.1f} %)')
    assert cut > 0.25


def test_simulate_duration_runs_the_first_seconds_of_the_scenarios_own_sea(tmp_path):
    """`sealab simulate X --duration D` runs the first D seconds of the scenario's sea, the sea
    the graph's wave generator publishes for `sealab run X --duration D`. A random sea drawn
    for the shorter length is another realisation (its FFT grid is the length's)."""
    import dataclasses
    import numpy as np
    from sealab_ros.core.run_summary import summarise
    from sealab_ros.core.simulate import simulate
    out = os.path.join(tmp_path, 'run')
    assert main(['simulate', 'default', '--duration', '4', '--out', out]) == 0
    with open(os.path.join(out, 'summary.json')) as handle:
        summary = json.load(handle)
    sc = load_scenario('default')
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    keep = int(round(4.0 / sc.internal_dt)) + 1
    every = int(round(1.0 / (sc.output_rate * sc.internal_dt)))
    result = simulate(model, t[:keep], u[:keep], ud[:keep], output_every=every)
    own = summarise(result, dataclasses.replace(sc, duration=4.0))
    assert summary['simulated_s'] == pytest.approx(4.0)
    assert summary['rms_vertical_accel_g'] == pytest.approx(own['rms_vertical_accel_g'],
                                                            rel=1e-9)
    _, u_short, _, _ = sea_record(dataclasses.replace(sc, duration=4.0), model)
    assert np.max(np.abs(u_short[:keep] - u[:keep])) > 0.01   # why it matters


def test_simulate_runs_the_sea_hook_from_the_ukf_on_the_jumping_craft(tmp_path, capsys):
    """sealab_sea_hook offline as the graph runs it: the sea-hook (40 kN s/m, the hull hooked
    to mean sea level) on the UKF's estimate, against sealab_cruise's passive 5 kN s/m on the
    same 10 s of sea (measured: 1.097 -> 0.521 g, end-stop hits 2 and 2; the graph's
    reports of the same runs read 1.098 -> 0.555 g)."""
    figures = {}
    for name in ('sealab_cruise', 'sealab_sea_hook'):
        out = os.path.join(tmp_path, name)
        assert main(['simulate', name, '--duration', '10', '--out', out]) == 0
        with open(os.path.join(out, 'summary.json')) as handle:
            figures[name] = json.load(handle)
    assert 'law sea_hook from the state estimate' in capsys.readouterr().out
    passive, hooked = figures['sealab_cruise'], figures['sealab_sea_hook']
    cut = 1.0 - hooked['rms_vertical_accel_g'] / passive['rms_vertical_accel_g']
    print(f'\nsea-hook from the UKF, 10 s: RMS hull vertical acceleration '
          f'{passive["rms_vertical_accel_g"]:.4f} -> {hooked["rms_vertical_accel_g"]:.4f} g '
          f'({100 * cut:.1f} %), end-stop hits {passive["end_stop_hits"]} -> '
          f'{hooked["end_stop_hits"]}')
    assert cut > 0.3
    assert sum(hooked['end_stop_hits'].values()) <= sum(passive['end_stop_hits'].values())


def test_cli_reports_bad_input_without_traceback(tmp_path, capsys):
    path = write_scenario(tmp_path, sea={'hs': -1.0})
    assert main(['simulate', path]) == 2
    err = capsys.readouterr().err
    assert 'hs' in err and 'Traceback' not in err


def test_vessel_verb_prints_modes(capsys):
    assert main(['vessel', 'fridsma_cabin']) == 0
    printed = capsys.readouterr().out
    assert 'static deflection suspension_front: 699.3 mm' in printed
    assert 'zeta' in printed


def test_vessel_verb_prints_every_shipped_vessel_and_variant(capsys):
    """Including the Cummins variant, whose modes carry the radiation memory's states."""
    import numpy as np
    from sealab_ros.core.linear_analysis import modes
    from sealab_ros.core.model import build_model
    from sealab_ros.core.vessel_file import config_dir
    folder = os.path.join(config_dir(), 'vessels')
    names = []
    for file in sorted(os.listdir(folder)):
        if file.endswith('.yaml'):
            with open(os.path.join(folder, file), encoding='utf-8') as handle:
                raw = yaml.safe_load(handle)
            names += [raw['name']] + [f'{raw["name"]}:{v}' for v in raw.get('variants', {})]
    assert 'rescue_catamaran:bem_cummins' in names
    for name in names:
        assert main(['vessel', name]) == 0, (name, capsys.readouterr().err)
        assert ' mode ' in capsys.readouterr().out, name
    cummins = build_model('rescue_catamaran:bem_cummins')
    roots = np.linalg.eigvals(cummins.cummins_state_matrices()[0])
    listed = [m.eigenvalue for m in modes(cummins)]
    assert len(listed) == np.sum(roots.imag >= -1e-12) > 2 * cummins.n
    assert all(np.min(np.abs(roots - value)) < 1e-9 for value in listed)


def test_vessel_verb_prints_an_overdamped_root_as_a_time_constant(capsys):
    """The three-wing craft's hull heave has real roots: a time constant, not 'zeta 1.000'."""
    from sealab_ros.core.linear_analysis import modes
    from sealab_ros.core.model import build_model
    real = [m for m in modes(build_model('sealab_three_wing')) if m.eigenvalue.imag == 0.0]
    assert real
    assert main(['vessel', 'sealab_three_wing']) == 0
    printed = capsys.readouterr().out
    for root in real:
        assert f'time constant {-1.0 / root.eigenvalue.real:7.3f} s (overdamped)' in printed
    assert 'zeta  1.000' not in printed
