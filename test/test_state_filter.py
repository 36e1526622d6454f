"""Vessel state filter (core/state_filter.py): model, consistency on long runs, dropouts.

Offline in the core: simulate() a seeded sea, emulate the IMUs (imu_model, the scenario's
preset at the control rate) and the potentiometers, run the filter, compare with the truth.
Consistency is judged over ENSEMBLE_RUNS independent runs (Bar-Shalom et al. 2001, sec.
5.4.2): the ensemble-average NEES and NIS at each step after SETTLE seconds against their
two-sided 95 % chi-square bands, and each run's time averages against a Student-t interval
from their scatter over the runs (test_run_averages_over_the_ensemble says why not one run's).
"""
import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from sealab_ros.core import state_filter as sf
from sealab_ros.core.errors import InputError
from sealab_ros.core.filter_trial import core_run, trial_filter, trial_sensors
from sealab_ros.core.heave_filter import HeaveEstimator, HeaveFilter
from sealab_ros.core.scenario import design_sea_record, load_scenario, sea_record
from sealab_ros.core.simulate import simulate

SETTLE = 10.0
DURATION = 60.0

# (scenario, sea changes): the shipped vessels in their shipped seas, the two catamarans in a
# moderate one (Hs 0.15 m, where their pontoons' strips stay wet) besides their shipped bow seas.
CASES = {
    'fridsma_cabin': ('fridsma_regular_head', None),
    'rescue_catamaran': ('default', {'hs': 0.15}),
    'sealab_three_wing': ('sealab_cruise', {'wind_speed_kn': 5.0}),
    'wamv16': ('wamv16_survey', {'hs': 0.15}),
}


def setup(scenario_name, sea=None, duration=DURATION, **filter_args):
    """(scenario, model, result, StateFilter, sensors): the linear filter built directly on
    the design sea's fit (filter_args override its options), over a core run."""
    run = core_run(scenario_name, duration, sea=sea)
    sc, model = run.scenario, run.model
    sea = sf.sea_model_from_record(model, run.design_u, run.design_ud, sc.internal_dt,
                                   step=run.dt,
                                   accel_noise_std=sf.accel_noise_std(sc.imu_preset, run.dt))
    filter_args.setdefault('wave_damping_ratio', sea.damping_ratio)
    filter_args.setdefault('colour_ratio', sea.colour_ratio)
    filt = sf.StateFilter(model, run.dt, sea.force_std, sea.frequency, mounts=run.mounts,
                          imu=sc.imu_preset, stroke_noise_std=sc.stroke_noise_std, **filter_args)
    return sc, model, run.result, filt, trial_sensors(run, filt)


_RUNS = {}


def consistency_run(vessel):
    if vessel not in _RUNS:
        scenario, sea = CASES[vessel]
        sc, model, result, filt, sensors = setup(scenario, sea)
        out = sf.run_filter_offline(filt, result, sensors)
        _RUNS[vessel] = (model, result, out)
    return _RUNS[vessel]


def figures(vessel):
    """A single run's heave errors, and its NEES and NIS after SETTLE against the two-sided
    95 % bounds of its independent samples (printed only: they miss the per-run draws, see
    test_run_averages_over_the_ensemble).

    The motion states' NEES (q, q') and the NIS are time averages: their bound counts the
    independent samples in each series (its integrated autocorrelation time,
    sf.independent_samples). The biases' and sensor-error terms' errors are (nearly) constant
    over a run: one chi-square draw per run, which a time average cannot multiply (it holds
    that draw in its mean, which the autocorrelation time removes). Their NEES is judged as
    one sample of its dimension: the bound of one draw, which covers their time average (no
    wider than one draw) at 95 % or more. The ensemble test checks them over independent
    draws."""
    model, result, out = consistency_run(vessel)
    sel = result.t >= SETTLE
    nees, nis = out.nees[sel], out.nis[sel]
    motion, sensor = out.nees_motion[sel], out.nees_sensor[sel]
    dim_z = float(out.nis_dim[sel].mean())
    n_motion, n_nis = sf.independent_samples(motion), sf.independent_samples(nis)
    cabin = model.dof_index(model.spec.cabin + '.heave')
    heave_err = out.rms_error(cabin, SETTLE)
    rate_err = out.rms_error(model.n + cabin, SETTLE)
    heave_rms = float(np.sqrt(np.mean(result.q[sel, cabin] ** 2)))
    rate_rms = float(np.sqrt(np.mean(result.v[sel, cabin] ** 2)))
    motion_bounds = sf.chi2_bounds(out.motion_dim, n_motion)
    sensor_bounds = sf.chi2_bounds(out.sensor_dim, 1)
    nis_bounds = sf.chi2_bounds(dim_z, n_nis)
    print(f'\n{vessel} ({result.solver}, {DURATION - SETTLE:g} s): NEES {nees.mean():.2f} '
          f'(dim {len(out.checked)}): motion {motion.mean():.2f} in '
          f'{np.round(motion_bounds, 2)} (dim {out.motion_dim}, {n_motion} independent of '
          f'{len(motion)}), sensor errors {sensor.mean():.2f} in {np.round(sensor_bounds, 2)} '
          f'(dim {out.sensor_dim}, one draw); NIS {nis.mean():.2f} in '
          f'{np.round(nis_bounds, 2)} (dim {dim_z:.1f}, {n_nis} independent); cabin heave rms '
          f'error {heave_err * 1e3:.2f} mm of {heave_rms * 1e3:.1f} mm, heave rate '
          f'{rate_err * 1e3:.2f} mm/s of {rate_rms * 1e3:.1f} mm/s')
    return dict(nees=float(nees.mean()), motion_nees=float(motion.mean()),
                motion_bounds=motion_bounds, sensor_nees=float(sensor.mean()),
                sensor_bounds=sensor_bounds, nis=float(nis.mean()), nis_bounds=nis_bounds,
                heave_err=heave_err, heave_rms=heave_rms, rate_err=rate_err, rate_rms=rate_rms)


def test_block_van_loan_is_van_loan_on_the_whole():
    """F and Q by blocks of coupled states equal filterpy's van Loan on the whole: for the
    state filter of each linear vessel (constant and semi-active, at several dampings) and a
    synthetic case with lone decaying, lone random-walk and noise-coupled states."""
    from filterpy.common import van_loan_discretization
    from sealab_ros.core import state_ukf
    rng = np.random.default_rng(5)
    A = np.zeros((6, 6))
    A[:2, :2] = [[0.0, 1.0], [-40.0, -0.6]]
    A[2, 2] = -3.0                          # alone, decaying
    A[4, 4] = -0.5                          # coupled to 5 through the noise only
    G = np.zeros((6, 3))
    G[1, 0], G[2, 1], G[3, 2] = 2.0, 0.7, 0.3   # 3: a random walk
    G[4, 2] = G[5, 2] = 1.1
    cases = [('synthetic', A, G)]
    for scenario in ('default', 'fridsma_regular_head'):
        sc = load_scenario(scenario)
        model = sc.model()
        _, u, ud, _ = design_sea_record(dataclasses.replace(sc, duration=20.0), model)
        for semi_active in (False, True):
            filt, _, _ = state_ukf.make_state_filter(
                model, 0.005, u, ud, sc.internal_dt, kind='kf', imu=sc.imu_preset,
                mounts=sc.imus or model.mount_names, semi_active=semi_active)
            for c in (model.sus_c_min, model.sus_c, model.sus_c_max):
                filt.set_damping(c * rng.uniform(0.9, 1.1, len(c)))
                A_c, G_c, _, _ = filt.continuous_matrices()
                cases.append((f'{scenario} semi_active={semi_active}', A_c, G_c))
    for name, A, G in cases:
        F0, Q0 = van_loan_discretization(A, G, 0.005)
        F, Q, blocks = sf.block_van_loan(A, G, 0.005)
        assert len(set(blocks)) > 1, name
        np.testing.assert_allclose(F, F0, rtol=0, atol=1e-12 * np.abs(F0).max(), err_msg=name)
        np.testing.assert_allclose(Q, Q0, rtol=0, atol=1e-12 * np.abs(Q0).max(), err_msg=name)


def test_process_and_measurement_model_are_the_vessel_model():
    sc = load_scenario('default')
    model = sc.model()
    filt = sf.StateFilter(model, 0.005, np.full(model.n, 100.0), 3.0)
    A, _, C, _ = filt.continuous_matrices()
    n = model.n
    np.testing.assert_array_equal(A[n:2 * n, :n], -model.M_inv @ model.K)
    np.testing.assert_array_equal(A[n:2 * n, n:2 * n], -model.M_inv @ model.C)
    H, D = filt.measurement_matrix()
    np.testing.assert_array_equal(H[-model.n_suspensions:, :n], model.sus_G)
    # The stroke rows carry the roll lever arm the heave filter leaves out.
    roll = model.dof_index('platform.roll')
    assert abs(H[-1, roll]) == pytest.approx(0.815)
    # The damping commanded is in the model: one step of the filter is the vessel model with
    # that damping (expm of A with C(c)), and the accelerometer rows read C(c) q'.
    F_nominal, _, _ = filt.transition(0.005)
    filt.set_damping([600.0, 40.0])
    x0 = np.zeros(filt.dim_x)
    x0[n:2 * n] = [0.3, 0.2, -0.1, 0.4]
    F, _, _ = filt.transition(0.005)
    A_c, _, C_c, _ = filt.continuous_matrices([600.0, 40.0])
    np.testing.assert_allclose(C_c, model.C + model.sus_G.T @ np.diag([306.0, -254.0])
                               @ model.sus_G)
    exact = scipy.linalg.expm(A_c * 0.005) @ x0
    np.testing.assert_allclose(F @ x0, exact, rtol=1e-9, atol=1e-12)
    assert np.abs((F - F_nominal) @ x0).max() > 1e-3   # and not the nominal model's step
    H_c, _ = filt.measurement_matrix()
    filt_plain = sf.StateFilter(model, 0.005, np.full(model.n, 100.0), 3.0, compensate_delay=False)
    filt_plain.set_damping([600.0, 40.0])
    H_plain, _ = filt_plain.measurement_matrix()
    for k, (mount, axis) in enumerate(filt_plain.accel_channels):
        if axis == 2:   # vertical specific force: vertical . q'' with C(c)
            kin = model.mounts[mount]
            np.testing.assert_allclose(H_plain[k, n:2 * n],
                                       -kin.vertical_q @ model.M_inv @ C_c, atol=1e-9)
    assert H_c.shape == H_plain.shape
    with pytest.raises(InputError, match='damping'):
        filt.set_damping([1.0])
    with pytest.raises(InputError, match='sea_force_std'):
        sf.StateFilter(model, 0.005, [1.0], 3.0)
    with pytest.raises(InputError, match='mounts'):
        sf.StateFilter(model, 0.005, np.ones(n), 3.0, mounts=['nowhere'])


@pytest.mark.parametrize('vessel', ['fridsma_cabin', 'rescue_catamaran', 'wamv16'])
def test_heave_estimate_tracks_truth_on_long_runs(vessel):
    f = figures(vessel)
    assert f['heave_err'] < 0.1 * f['heave_rms']
    assert f['rate_err'] < 0.05 * f['rate_rms']


# -- Monte Carlo consistency: the ensemble over independent seas and IMU draws ---------------
# Bar-Shalom, Li and Kirubarajan 2001, sec. 5.4.2: over M independent runs the ensemble-average
# NEES (NIS) at each step, times M, is chi-square with M * dim dof for a consistent filter, so
# about 95 % of the steps fall in the two-sided 95 % band. Unlike a single run's time average
# this holds with constant error states (biases, scale factors): each run draws its own.
ENSEMBLE_RUNS = 8
ENSEMBLE_DURATION = 30.0
#: Least fraction of steps inside the band (95 % nominal; the steps are correlated, so the
#: fraction itself scatters by a few per cent).
ENSEMBLE_INSIDE = 0.90
ENSEMBLE_FILTER = {'fridsma_cabin': 'kf', 'rescue_catamaran': 'kf', 'sealab_three_wing': 'ukf',
                   'wamv16': 'kf'}
ENSEMBLE_NIS_STATUS = {
    'sealab_three_wing': 'UKF ensemble (8 x 30 s, told of the start-up ramp as the node '
                         'tells it; NEES 19.4 of 20, 96.9 % of steps in band, 60.5 and 0 % '
                         'while the update reused the propagated sigma points, which carry no '
                         'process noise): NIS 4.89 of 7, 54.6 % in band: pessimistic, the hull '
                         'z reading at y^2/S 0.23 (its predicted spread 4 times the '
                         'innovations: half of it the never-wet keels the sigma points wet, '
                         'the rest the skid rates through the dampers; docs/estimator.md '
                         'item 19)',
}
_ENSEMBLES = {}


def ensemble(vessel):
    """Per-step ensemble-average NEES and NIS of ENSEMBLE_RUNS seeded runs (seeds 1..M: sea,
    IMU draws and noise all independent), with their dims and the time-averages."""
    if vessel in _ENSEMBLES:
        return _ENSEMBLES[vessel]
    nees, nis, run_motion, run_sensor, run_nis = [], [], [], [], []
    for seed in range(1, ENSEMBLE_RUNS + 1):
        _, result, out, _, _, _ = filtered_run(vessel, ENSEMBLE_DURATION,
                                               ENSEMBLE_FILTER[vessel], seed=seed)
        sel = result.t >= SETTLE
        nees.append(out.nees[sel])
        nis.append(out.nis[sel])
        run_motion.append(float(out.nees_motion[sel].mean()))
        run_sensor.append(float(out.nees_sensor[sel].mean()))
        run_nis.append(float(np.mean(out.nis[sel] / out.nis_dim[sel])))
        dim_x, dim_z = len(out.checked), float(out.nis_dim[sel].mean())
        motion_dim, sensor_dim = out.motion_dim, out.sensor_dim
    nees, nis = np.mean(nees, axis=0), np.mean(nis, axis=0)
    M = ENSEMBLE_RUNS
    nees_band = sf.chi2_bounds(dim_x, M)
    nis_band = sf.chi2_bounds(dim_z, M)
    inside = (float(np.mean((nees >= nees_band[0]) & (nees <= nees_band[1]))),
              float(np.mean((nis >= nis_band[0]) & (nis <= nis_band[1]))))
    print(f'\n{vessel}, {M} x {ENSEMBLE_DURATION:g} s ({ENSEMBLE_FILTER[vessel]}): ensemble '
          f'NEES {nees.mean():.2f} (dim {dim_x}), {100 * inside[0]:.1f} % of steps in '
          f'{np.round(nees_band, 2)}; NIS {nis.mean():.2f} (dim {dim_z:.1f}), '
          f'{100 * inside[1]:.1f} % in {np.round(nis_band, 2)}')
    # Each run's time average, as the single-run checks take it, over the M runs: the runs
    # are independent (each draws its own sea, biases and sensor errors), so their mean has a
    # Student-t interval from their own scatter, which holds the per-run draws of the
    # constants that one run's time average cannot see (nor its independent-sample bound).
    per_run = {'motion NEES': np.asarray(run_motion) / motion_dim,
               'sensor-error NEES': np.asarray(run_sensor) / sensor_dim,
               'NIS': np.asarray(run_nis)}
    intervals = {name: student_t_interval(v) for name, v in per_run.items()}
    for name, values in per_run.items():
        print(f'{vessel}: per-run {name} / dim {np.round(values, 3)}, mean '
              f'{values.mean():.3f} in {np.round(intervals[name], 3)}')
    _ENSEMBLES[vessel] = dict(inside=inside, nees=float(nees.mean()), nis=float(nis.mean()),
                              dim_x=dim_x, dim_z=dim_z, intervals=intervals)
    return _ENSEMBLES[vessel]


def student_t_interval(values, confidence=0.95):
    """Two-sided Student-t interval of the mean of independent values."""
    from scipy import stats
    values = np.asarray(values, float)
    low, high = stats.t.interval(confidence, len(values) - 1, loc=values.mean(),
                                 scale=stats.sem(values))
    return float(low), float(high)


@pytest.mark.parametrize('vessel', sorted(CASES))
def test_ensemble_nees_within_95_percent_bands(vessel):
    assert ensemble(vessel)['inside'][0] >= ENSEMBLE_INSIDE


@pytest.mark.parametrize('vessel', sorted(CASES))
def test_ensemble_nis_within_95_percent_bands(vessel, request):
    if vessel in ENSEMBLE_NIS_STATUS:
        request.applymarker(pytest.mark.xfail(strict=True, reason=ENSEMBLE_NIS_STATUS[vessel]))
    assert ensemble(vessel)['inside'][1] >= ENSEMBLE_INSIDE


# Measured (seeded, deterministic) where the interval misses 1: strict xfails, they document
# the gap and fail loudly if the filter starts to meet it.
RUN_AVERAGE_NIS_STATUS = {
    'rescue_catamaran': 'per-run NIS / dim 0.856-0.920, mean 0.881 in [0.862, 0.900]: the IMU '
                        'noise, coloured by its anti-alias filter (lag-1 correlation 0.57 at '
                        'the filter rate), taken as white: the estimate keeps part of each '
                        "sample's noise and the next prediction cancels part of the next "
                        '(platform z y^2/S 0.73, pontoons z 0.83). The filter that carries '
                        "it (antialias_states, antialias_noise='state', floor 0, 1 % drift) "
                        'holds it: 1.001 in [0.975, 1.027], but 89.5 % of steps in the NEES '
                        'band (docs/estimator.md item 23)',
    'wamv16': 'per-run NIS / dim 0.924-1.011, mean 0.959 in [0.935, 0.983]: the coloured IMU '
              'noise, as on the rescue catamaran (the z accelerometers read below their '
              'predicted variance); the filter that carries it holds it, 0.991 in '
              '[0.964, 1.018], and every ensemble figure (docs/estimator.md item 23)',
    'sealab_three_wing': 'UKF, per-run NIS / dim 0.673-0.709, mean 0.699 in [0.689, 0.709]: '
                         'pessimistic, the hull z reading at y^2/S 0.23 (its predicted '
                         'spread 4 times the innovations: the never-wet keels and the skid '
                         'rates; docs/estimator.md item 19)',
}


@pytest.mark.parametrize('vessel', sorted(CASES))
def test_run_averages_over_the_ensemble(vessel):
    """Each run's time-averaged NEES, per dof, over the ensemble's M independent runs: the
    motion states' (q, q') and the biases' and sensor-error terms', each mean of M per-run
    averages inside a Student-t 95 % interval from their scatter that holds 1.

    Not one run's time average against the chi-square bound of its independent samples:
    part of the error is a draw per run (the biases' and sensor errors' and, through them,
    the slow part of the heave), which that bound cannot see (the autocorrelation time
    removes the series' mean, which holds the draw). Measured, 50 s runs, seeds 1-3: the
    motion NEES read 6.84 and 5.13 of 8 on rescue_catamaran (bounds 7.3-8.7 and 7.2-8.9),
    12.8 of 14 on wamv16 (13.2-14.9), where the scenario's seed had passed; over the ensemble
    the per-run values scatter from 0.57 to 1.18 times their dimension."""
    e = ensemble(vessel)
    for name in ('motion NEES', 'sensor-error NEES'):
        low, high = e['intervals'][name]
        assert low <= 1.0 <= high, (name, low, high)


@pytest.mark.parametrize('vessel', sorted(CASES))
def test_run_average_nis_over_the_ensemble(vessel, request):
    """Each run's time-averaged NIS per row used, over the ensemble's runs: the mean of the M
    per-run averages inside a Student-t 95 % interval that holds 1."""
    if vessel in RUN_AVERAGE_NIS_STATUS:
        request.applymarker(pytest.mark.xfail(strict=True,
                                              reason=RUN_AVERAGE_NIS_STATUS[vessel]))
    low, high = ensemble(vessel)['intervals']['NIS']
    assert low <= 1.0 <= high, (low, high)


def test_sea_model_of_a_lift_off_sea_fits_the_linear_model_residual():
    """Where contacts lift off, the linear filter's disturbance is fitted to what the linear
    model lacks along the core's response (rougher and larger than the sea force); a model
    the core cannot hold falls back to the sea force instead of stopping the estimator."""
    sc = dataclasses.replace(load_scenario('rescue_impact_large_heave'), duration=12.0)
    model = sc.model()
    _, u, ud, _ = sea_record(sc, model)
    dt = sc.control_every * sc.internal_dt
    linear = sf.sea_model_from_record(model, u, ud, sc.internal_dt, step=dt)
    lifted = sf.sea_model_from_record(model, u, ud, sc.internal_dt, step=dt, nonlinear=True)
    heave = model.dof_index('pontoon_left.heave')
    print(f'\npontoon force std {linear.force_std[heave]:.0f} -> {lifted.force_std[heave]:.0f} '
          f'N, colour {linear.colour_ratio:.2f} -> {lifted.colour_ratio:.2f}')
    assert lifted.force_std[heave] > 1.5 * linear.force_std[heave]
    assert lifted.colour_ratio > 5.0 * linear.colour_ratio
    # The diverging end stop of test_faults: 1e8 N/m at a 5 ms step.
    stop = {'stiffness': 1.0e8, 'damping': 0.0}
    overrides = {f'elements.suspension_{side}.{key}': value for side in ('left', 'right')
                 for key, value in (('end_stop', stop), ('stroke_limits', [-0.002, 0.002]))}
    sc = dataclasses.replace(load_scenario('default'), duration=3.0, internal_dt=0.005,
                             vessel_overrides=overrides)
    model = sc.model()
    _, u, ud, _ = sea_record(sc, model)
    assert sf.linear_model_residual(model, u, ud, sc.internal_dt) is None
    fallback = sf.sea_model_from_record(model, u, ud, sc.internal_dt, nonlinear=True)
    np.testing.assert_allclose(fallback.force_std,
                               sf.sea_model_from_record(model, u, ud, sc.internal_dt).force_std)


def test_lift_off_sea_model_uses_the_whole_record():
    """The residual covers RESIDUAL_WINDOW only. Where nothing lifts off in it, it is the sea
    force there, and the model is the whole record's sea force's (rescue, Hs 0.15 m, seed 1:
    the window held 178 N of the 270 N std the whole 120 s give). Where it adds to the sea
    force, its std is the whole record's sea force's scaled by what it adds over the window
    (the impact sea's slams)."""
    run = seeded_run('rescue_catamaran', 2.0, 1)
    model, u, ud = run.model, run.design_u, run.design_ud
    dt = run.scenario.internal_dt
    residual = sf.linear_model_residual(model, u, ud, dt)
    sea = u @ model.E_u.T + ud @ model.E_v.T
    window = sea[:len(residual)]
    heave = model.dof_index('pontoon_left.heave')
    np.testing.assert_allclose(residual[:, heave], window[:, heave], rtol=1e-6,
                               atol=1e-6 * np.abs(window[:, heave]).max())
    lifted = sf.sea_model_from_record(model, u, ud, dt, nonlinear=True)
    whole, _ = sf.disturbance_from_record(model, u, ud, dt)
    print(f'\npontoon std over the window {window[:, heave].std():.1f} N, whole record '
          f'{whole[heave]:.1f} N, model {lifted.force_std[heave]:.1f} N')
    assert window[:, heave].std() < 0.8 * whole[heave]
    np.testing.assert_allclose(lifted.force_std, whole, rtol=1e-6, atol=1e-9)
    sea_only = sf.sea_model_from_record(model, u, ud, dt)
    np.testing.assert_array_equal(lifted.force_std, sea_only.force_std)
    assert lifted[1:] == sea_only[1:]           # w0, zeta, bandwidth, colour: the same fit
    # Where the residual adds to the sea force, by its ratio there.
    sc = load_scenario('rescue_impact_large_heave')
    model = sc.model()
    _, u, ud, _ = sea_record(sc, model)
    residual = sf.linear_model_residual(model, u, ud, sc.internal_dt)
    sea = u @ model.E_u.T + ud @ model.E_v.T
    lifted = sf.sea_model_from_record(model, u, ud, sc.internal_dt, nonlinear=True)
    heave = model.dof_index('pontoon_left.heave')
    ratio = residual[:, heave].std() / sea[:len(residual), heave].std()
    assert ratio > 1.5
    assert lifted.force_std[heave] == pytest.approx(ratio * sea[:, heave].std(), rel=1e-9)


def test_sea_model_is_fitted_to_the_scenario_spectrum():
    """A regular sea gets a narrow resonator, a JONSWAP sea a broader one; the stationary
    prior solves the process model's Lyapunov equation."""
    fits = {}
    for vessel, (scenario, sea) in CASES.items():
        sc = load_scenario(scenario)
        sc = dataclasses.replace(sc, duration=40.0, **({'sea': {**sc.sea, **sea}} if sea else {}))
        model = sc.model()
        _, u, ud, _ = sea_record(sc, model)
        fits[vessel] = sf.sea_model_from_record(model, u, ud, sc.internal_dt)
    print('\n' + ', '.join(f'{v}: w0 {f.frequency:.2f} rad/s, zeta {f.damping_ratio:.3f}'
                           for v, f in fits.items()))
    assert fits['fridsma_cabin'].damping_ratio < 0.05           # regular: one line
    assert fits['rescue_catamaran'].damping_ratio > 0.1           # JONSWAP: a band
    sc = load_scenario('default')
    model = sc.model()
    filt = sf.StateFilter(model, 0.005, np.full(model.n, 100.0), 3.0, initial='stationary')
    A, G, _, _ = filt.continuous_matrices()
    dyn = slice(0, filt.n_motion)
    X = filt.kf.P[dyn, dyn]
    residual = A[dyn, dyn] @ X + X @ A[dyn, dyn].T + G[dyn] @ G[dyn].T
    assert np.abs(residual).max() < 1e-8 * np.abs(G[dyn] @ G[dyn].T).max()
    with pytest.raises(InputError, match='initial'):
        sf.StateFilter(model, 0.005, np.full(model.n, 100.0), 3.0, initial='somewhere')


#: (w0, zeta, corner ratio, std, step) of the force chain the fit tests draw a record from.
KNOWN_RESONATOR = (2.0, 0.1, 5.0, 300.0, 0.005)


def known_resonator_record(duration):
    """(n, 1) noise-free force drawn from the filter's own force chain (KNOWN_RESONATOR)."""
    from filterpy.common import van_loan_discretization
    w0, zeta, ratio, sigma, step = KNOWN_RESONATOR
    wc = ratio * w0
    A = np.array([[0.0, 1.0, 0.0, 0.0], [-w0 * w0, -2.0 * zeta * w0, 1.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, -wc * wc, -2.0 * wc]])
    G = np.zeros((4, 4))
    G[3, 3] = math.sqrt(4.0 * wc ** 3)
    F, Q = van_loan_discretization(A, G, step)
    Q *= (sigma / math.sqrt(sf.wave_force_covariance(w0, zeta, wc)[1, 1])) ** 2
    rng = np.random.default_rng(7)
    n = int(duration / step)
    noise = rng.multivariate_normal(np.zeros(4), 0.5 * (Q + Q.T), size=n)
    x = np.zeros(4)
    force = np.empty(n)
    for k in range(n):
        x = F @ x + noise[k]
        force[k] = x[1]
    return force[:, None]


def test_sea_force_fit_recovers_a_known_resonator():
    """Maximum likelihood on a record drawn from the model itself (zeta 0.1, corner 5 w0),
    noise-free as the design sea's force is, with the accelerometer's noise declared, gives
    its zeta and corner back; the spectral half-power band of the same record is what the
    joint fit improves on. Without the declared noise in the innovations (the fit before
    docs/estimator.md item 23) it read zeta 0.13 and the corner 4.09 w0."""
    w0, zeta, ratio, sigma, step = KNOWN_RESONATOR
    force = known_resonator_record(600.0)
    force_noise = 0.03 * sigma
    w0_fit, zeta_spectral = sf.resonance_fit(force, step)
    zeta_fit, ratio_fit = sf.sea_force_fit(force, step, step, w0, zeta_spectral, [force_noise])
    print(f'\nknown zeta 0.1, corner 5 w0: spectral zeta {zeta_spectral:.3f} (peak {w0_fit:.2f} '
          f'rad/s), fitted zeta {zeta_fit:.3f}, corner {ratio_fit:.2f} w0')
    assert zeta_fit == pytest.approx(zeta, rel=0.1)
    assert ratio_fit == pytest.approx(ratio, rel=0.1)
    assert abs(zeta_fit - zeta) < abs(zeta_spectral - zeta)
    # Without the joint fit only the corner moves.
    kept, _ = sf.sea_force_fit(force, step, step, w0, 0.3, [force_noise], fit_damping=False)
    assert kept == 0.3


def test_sea_force_fit_concentrated_takes_a_line_for_a_line():
    """A regular sea's force is one line. The default criterion keeps zeta up there: the
    record's sample mean over a part period leaves a constant the resonator cannot hold, and
    a narrow resonator's predictor started at zero takes the record to lock on. With the
    mean and the initial state concentrated out the fit reads the line: zeta near its floor
    and the smoothest drive (docs/estimator.md item 24; the Fridsma sea after its ramp:
    0.0239 / 9.84 -> 0.00001 / 1.00)."""
    step, w0_true, amplitude = 0.01, 8.02, 290.0
    t = np.arange(0.0, 117.0, step)
    force = (amplitude * np.cos(w0_true * t + 0.8))[:, None]     # 149.3 periods
    w0, zeta_spectral = sf.resonance_fit(force, step)
    noise = [0.234]                     # the Fridsma hull heave's accelerometer noise, N
    default = sf.sea_force_fit(force, step, step, w0, zeta_spectral, noise, zeta_min=1e-5)
    line = sf.sea_force_fit(force, step, step, w0, zeta_spectral, noise, concentrate=True,
                            zeta_min=1e-5)
    print(f'\nline at {w0_true} rad/s (peak {w0:.4f}): default zeta {default[0]:.5f} corner '
          f'{default[1]:.2f}; concentrated {line[0]:.5f} / {line[1]:.2f}')
    # Near the floor: the Welch peak is 0.5 % off the line here (the Fridsma sea's 0.36 %),
    # which wants a little bandwidth (2.7e-5 against the floor 1e-5).
    assert line[0] < 1e-4 and line[1] < 1.05
    assert default[0] > 100 * line[0]


def test_sea_force_fit_over_a_horizon_recovers_a_known_resonator_and_a_line():
    """zeta by the quarter-period prediction error (``zeta_horizon``, the corner one step
    ahead) is consistent too: on a record of the chain itself it gives zeta and the corner
    back; on a line it takes the floor (docs/estimator.md item 24)."""
    w0, zeta, ratio, sigma, step = KNOWN_RESONATOR
    force = known_resonator_record(300.0)
    quarter = 0.25 * 2.0 * math.pi / w0
    zeta_fit, ratio_fit = sf.sea_force_fit(force, step, step, w0, 0.3, [0.03 * sigma],
                                           concentrate=True, zeta_horizon=quarter)
    print(f'\nknown zeta 0.1, corner 5 w0: over a quarter period zeta {zeta_fit:.3f}, corner '
          f'{ratio_fit:.2f} w0')
    assert zeta_fit == pytest.approx(zeta, rel=0.15)
    assert ratio_fit == pytest.approx(ratio, rel=0.15)
    t = np.arange(0.0, 117.0, 0.01)
    line = (290.0 * np.cos(8.02 * t + 0.8))[:, None]
    w0_line, _ = sf.resonance_fit(line, 0.01)
    zeta_line, _ = sf.sea_force_fit(line, 0.01, 0.01, w0_line, 0.03, [0.234], concentrate=True,
                                    zeta_min=1e-5, zeta_horizon=0.25 * 2.0 * math.pi / w0_line)
    print(f'line: zeta {zeta_line:.5f}')
    assert zeta_line < 1e-4


def test_design_sea_is_the_sea_state_not_the_plants_realisation():
    """The estimator's design sea: a random sea's spectrum from an independent seed (neither
    the run's seed nor another run's), at least DESIGN_RECORD_MIN long; a regular sea is its
    own, continued."""
    from sealab_ros.core import scenario as scenario_mod
    sc = dataclasses.replace(load_scenario('default'), duration=30.0)
    model = sc.model()
    _, u, _, _ = sea_record(sc, model)
    t_design, u_design, _, _ = design_sea_record(sc, model)
    assert t_design[-1] >= scenario_mod.DESIGN_RECORD_MIN - sc.internal_dt
    assert scenario_mod.design_seed(sc.seed) not in range(0, 1000)
    # Another realisation of the same variance (over the steady part): the same record would
    # differ by nothing, an independent one by sqrt(2) std.
    steady = slice(int(10.0 / sc.internal_dt), len(u))
    a, b = u[steady, 0], u_design[steady, 0]
    assert np.std(a - b) > np.std(a)
    assert np.std(b) == pytest.approx(np.std(a), rel=0.25)
    again = design_sea_record(sc, model)[1]
    np.testing.assert_array_equal(again, u_design)          # seeded: reproducible
    regular = dataclasses.replace(load_scenario('fridsma_regular_head'), duration=5.0)
    model = regular.model()
    own = sea_record(regular, model)[1]
    np.testing.assert_allclose(design_sea_record(regular, model)[1][:len(own)], own,
                               rtol=0, atol=1e-12)


def test_sensor_error_states_are_the_imu_model_terms():
    """The scale-factor / misalignment states: their truth is the ImuModel's own transform,
    and the linearised rows read T f (the EKF form)."""
    sc, model, result, filt, sensors = setup('fridsma_regular_head', duration=2.0)
    truth = sensors.sensor_error_truth(filt)
    assert truth.shape == (len(filt._term_col),)
    x = np.zeros(filt.dim_x)
    x[:model.n] = 0.01
    x[filt._term_col] = truth
    H, offset = filt.linearised_measurement(x)
    H0, _ = filt.measurement_matrix()
    rows = filt.motion_rows(H0)
    read = rows @ x
    expected = read.copy()
    np.add.at(expected, filt._term_row, truth * read[filt._term_source])
    np.testing.assert_allclose((H @ x - offset)[:len(read)], expected, rtol=1e-12, atol=1e-15)


def test_the_model_takes_the_damping_on_its_grid_and_caches_its_matrices():
    """A damping told is taken on a grid of DAMPING_LEVELS steps per damper through the
    nominal value (nominal, c_min and c_max exact; at most half a step off elsewhere), the
    matrices are those of the grid value, and the cache is bounded (least recently used out)."""
    sc = load_scenario('default')
    model = sc.model()
    filt = sf.StateFilter(model, 0.005, np.full(model.n, 100.0), 3.0)
    lo, hi, nominal = model.sus_c_min, model.sus_c_max, model.sus_c
    step = (hi - lo) / sf.DAMPING_LEVELS
    for c in (nominal, lo, hi):
        np.testing.assert_array_equal(filt.on_damping_grid(c), c)
    rng = np.random.default_rng(4)
    c = rng.uniform(lo, hi, size=(500, model.n_suspensions))
    grid = np.array([filt.on_damping_grid(ci) for ci in c])
    assert np.all(np.abs(grid - c) <= 0.5 * step + 1e-9)
    assert np.all((grid >= lo) & (grid <= hi))
    levels = (grid - nominal) / step
    on_grid = np.isclose(levels, np.round(levels)) | np.isclose(grid, lo) | np.isclose(grid, hi)
    assert on_grid.all()
    np.testing.assert_array_equal(filt.on_damping_grid(hi + 100.0), hi)   # clipped
    # The model is the grid value: the same F, Q, H as told that value exactly.
    told = 0.5 * (lo + hi) + 0.3 * step
    filt.set_damping(told)
    np.testing.assert_array_equal(filt.damping, told)
    exact = sf.StateFilter(model, 0.005, np.full(model.n, 100.0), 3.0, damping_levels=0)
    exact.set_damping(filt.model_damping)
    np.testing.assert_array_equal(exact.model_damping, filt.model_damping)
    for ours, theirs in zip(filt.transition(0.005) + filt._measurement(),
                            exact.transition(0.005) + exact._measurement()):
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-15)
    exact.set_damping(told)
    np.testing.assert_array_equal(exact.model_damping, told)
    # Bounded cache; a value seen again builds nothing.
    builds = filt.matrix_builds
    filt.set_damping(told + 0.1 * step)     # the same grid point
    filt.transition(0.005)
    filt._measurement()
    assert filt.matrix_builds == builds
    for ci in c[:sf.MATRIX_CACHE_SIZE + 40]:
        filt.set_damping(ci)
        filt.transition(0.005)
    assert len(filt._transition_cache) <= sf.MATRIX_CACHE_SIZE
    with pytest.raises(InputError, match='damping_levels'):
        sf.StateFilter(model, 0.005, np.full(model.n, 100.0), 3.0, damping_levels=2.5)
    with pytest.raises(InputError, match='damping_levels'):
        sf.StateFilter(model, 0.005, np.full(model.n, 100.0), 3.0, damping_levels=-1)


def test_sensor_errors_are_considered_and_misalignments_can_be_estimated():
    """By default every sensor-error term is a consider state (never corrected, its prior
    carried). With 'estimate_misalignment' the cross-axis terms are EKF states and converge to
    the IMU's own draw; the scale factors stay considered."""
    default = consistency_run('rescue_catamaran')[2].filter
    np.testing.assert_array_equal(default.considered_states, default._term_col)
    assert np.all(default.kf.x[default._term_col] == 0.0)
    scenario, sea = CASES['rescue_catamaran']
    sc, model, result, filt, sensors = setup(scenario, sea,
                                             sensor_error_update='estimate_misalignment')
    out = sf.run_filter_offline(filt, result, sensors)
    terms = filt.accel_sensor_terms + filt.gyro_sensor_terms
    cols = filt._term_col
    considered = set(filt.considered_states.tolist())
    assert considered == {c for c, (_, a, j) in zip(cols, terms) if a == j}
    truth = out.truth[-1, -len(cols):]
    estimate = out.x[-1, cols]
    std = np.sqrt(np.diag(filt.kf.P)[cols])
    prior = np.concatenate([filt.accel_term_std, filt.gyro_term_std])
    for k, (mount, a, j) in enumerate(terms):
        label = f'{mount} T[{a},{j}]: truth {truth[k]:+.4f}, estimate {estimate[k]:+.4f}'
        if a == j:
            assert estimate[k] == 0.0, label
            assert std[k] == pytest.approx(prior[k], rel=1e-6), label
        else:
            print(f'\n{label} (std {std[k]:.4f} of prior {prior[k]:.4f})')
            assert std[k] < 0.2 * prior[k], label
            assert abs(estimate[k] - truth[k]) < 3.0 * std[k] + 1e-4, label
    for mode, expected in (('consider', set(cols.tolist())), ('estimate', set()),
                           ('estimate_misalignment', considered)):
        other = sf.StateFilter(model, filt.dt, filt.sea_force_std, filt.wave_frequency,
                               mounts=filt.mounts, sensor_error_update=mode)
        assert set(other.considered_states.tolist()) == expected
    with pytest.raises(InputError, match='sensor_error_update'):
        sf.StateFilter(model, filt.dt, filt.sea_force_std, filt.wave_frequency,
                       sensor_error_update='sometimes')


def test_coloured_sensor_noise_as_states_raises_the_low_nis():
    """The IMU's white noise passes its anti-alias filter: the readings' noise is coloured.
    The linear filter's default takes it as white; with the filter and each sample's noise
    as states (antialias_states, antialias_noise='state') the low channel (the rescue
    platform z) and the NIS come up towards their dimension."""
    figures = {}
    for options in ({}, {'antialias_states': True, 'antialias_noise': 'state'}):
        scenario, sea = CASES['rescue_catamaran']
        sc, model, result, filt, sensors = setup(scenario, sea, duration=20.0, **options)
        channel = filt.measurement_names.index('f:platform_imu.z')
        ratios = []
        step = filt.step

        def timed_step(t, imu=None, strokes=None, filt=filt, step=step, ratios=ratios):
            x = step(t, imu, strokes)
            if filt.steps > 1 and filt.last_used.all():
                ratios.append(float(filt.kf.y[channel, 0] ** 2 / filt.kf.S[channel, channel]))
            return x
        filt.step = timed_step
        out = sf.run_filter_offline(filt, result, sensors)
        sel = result.t >= SETTLE
        figures[bool(options)] = (float(out.nis[sel].mean()), float(np.mean(ratios[2000:])),
                                  filt.dim_x)
    print(f'\nrescue, 20 s: NIS {figures[False][0]:.2f} -> {figures[True][0]:.2f} of 7, '
          f'platform z y^2/S {figures[False][1]:.3f} -> {figures[True][1]:.3f}, states '
          f'{figures[False][2]} -> {figures[True][2]}')
    assert figures[True][2] == figures[False][2] + 5 * 5      # 4 filter + 1 noise per channel
    assert figures[True][1] > figures[False][1] + 0.08
    assert figures[True][0] > figures[False][0] + 0.2
    with pytest.raises(InputError, match='antialias_noise'):
        sf.StateFilter(model, filt.dt, filt.sea_force_std, filt.wave_frequency,
                       antialias_noise='sometimes')


def test_clipped_imu_readings_are_not_fused_by_the_linear_filter():
    """A linear row cannot read a clip, and a clip is one-sided (a skid's slam): a reading at
    or beyond SATURATION_FRACTION of full scale, and its channel's readings for the anti-alias
    filter's settling time after it, are left out and counted. The UKF, whose readings clip
    as the IMU does, fuses them."""
    from sealab_ros.core import state_ukf
    sc = load_scenario('sealab_cruise')
    model = sc.model()
    filt = sf.StateFilter(model, 0.005, np.ones(model.n), 3.0, mounts=sc.imus,
                          imu=sc.imu_preset)
    full_scale = filt.imu.accel_spec.full_scale
    level = {m: (np.array([0.0, 0.0, model.gravity]), np.zeros(3)) for m in sc.imus}
    row = filt.measurement_names.index('f:skid_front_imu.z')
    imu_rows = slice(0, filt.n_imu_rows)
    hold = filt.saturation_hold
    assert 0.005 <= hold <= 0.05
    for sign, t0 in ((1.0, 1.0), (-1.0, 2.0)):
        reading = np.array([0.0, 0.0, sign * sf.SATURATION_FRACTION * full_scale])
        _, used = filt.measurement_vector({**level, 'skid_front_imu': (reading, np.zeros(3))},
                                          None, t=t0)
        assert not used[row] and np.count_nonzero(used[imu_rows]) == filt.n_imu_rows - 1
        _, used = filt.measurement_vector(level, None, t=t0 + hold - 1e-4)
        assert not used[row]
        _, used = filt.measurement_vector(level, None, t=t0 + hold + 1e-4)
        assert used[imu_rows].all()
    assert filt.saturated_readings == 4
    reading = np.array([0.0, 0.0, 0.99 * sf.SATURATION_FRACTION * full_scale])
    _, used = filt.measurement_vector({**level, 'skid_front_imu': (reading, np.zeros(3))},
                                      None, t=3.0)
    assert used[imu_rows].all()
    filt.measurement_vector({**level, 'skid_front_imu': (-reading / 0.99, np.zeros(3))},
                            None, t=4.0)
    filt.reset()                         # a restart forgets the hold
    _, used = filt.measurement_vector(level, None, t=4.0 + 1e-3)
    assert used[imu_rows].all() and filt.saturated_readings == 5
    assert state_ukf.UnscentedStateFilter.rejects_saturation is False


@pytest.mark.parametrize('sign', [1.0, -1.0])
def test_a_clipped_reading_is_fused_as_the_bound_it_is(sign):
    """The censored update: a reading known only to be past its clip moves the filter as
    conditioning the joint Gaussian of state and reading on that truncation does. Oracle: a
    Monte Carlo of 400 000 draws from the prior's joint Gaussian of the predicted reading,
    another state and the reading's noise, kept where the reading is past the bound (the
    full 38-state prior is too ill-conditioned to sample: eigenvalues up to 8e14)."""
    sc = load_scenario('sealab_cruise')
    model = sc.model()
    filt = sf.StateFilter(model, 0.005, np.full(model.n, 2.0e4), 20.0, mounts=sc.imus,
                          imu=sc.imu_preset, initial='stationary')
    row = filt.measurement_names.index('f:skid_front_imu.z')
    h = filt.measurement_matrix()[0][row].copy()
    h[list(filt.considered_states)] = 0.0      # the consider states take no gain
    x0, P0 = filt.kf.x[:, 0].copy(), filt.kf.P.copy()
    r = float(filt.R[row, row])
    mu, s = float(h @ x0), math.sqrt(float(h @ P0 @ h) + r)
    bound = mu + sign * 0.7 * s                # a clip above (below) the predicted reading
    rows = np.array([h, np.eye(filt.dim_x)[model.dof_index('hull.heave')]])
    rng = np.random.default_rng(5)
    draws = rng.multivariate_normal(rows @ x0, rows @ P0 @ rows.T, size=400_000)
    reading = draws[:, 0] + rng.normal(0.0, math.sqrt(r), len(draws))
    kept = draws[sign * (reading - bound) >= 0.0]
    filt._censored_update(row, bound, sign, h, r)
    x, P = filt.kf.x[:, 0], filt.kf.P
    for name, v, column in (('reading', rows[0], 0), ('hull heave', rows[1], 1)):
        mc_mean, mc_std = float(np.mean(kept[:, column])), float(np.std(kept[:, column]))
        mean, std = float(v @ x), math.sqrt(float(v @ P @ v))
        prior_std = math.sqrt(float(v @ P0 @ v))
        print(f'{name}: prior {float(v @ x0):+.4g} +- {prior_std:.4g}, censored update '
              f'{mean:+.4g} +- {std:.4g}, Monte Carlo {mc_mean:+.4g} +- {mc_std:.4g}')
        assert abs(mean - mc_mean) < 0.02 * prior_std
        assert abs(std - mc_std) < 0.02 * prior_std
    assert sign * (float(h @ x) - mu) > 0.5 * s        # pulled past the clip's side
    # A prediction far past the clip learns nothing from it.
    before = filt.kf.x.copy()
    filt._censored_update(row, float(h @ x) - sign * 50.0 * s, sign, h, r)
    np.testing.assert_array_equal(filt.kf.x, before)


# -- the unscented filter: the core model's nonlinear right-hand side ---------------------------

def seeded_run(vessel, duration, seed=None):
    """filter_trial.core_run of one CASES vessel, or of a shipped scenario by name as it is
    (seed None: the scenario's own): (scenario, model, result at the filter step, filter
    step, IMU mounts, design sea u and u')."""
    scenario, sea = CASES.get(vessel, (vessel, None))
    return core_run(scenario, duration, seed=seed, sea=sea)


def scenario_filter(vessel, duration, kind, seed=None, told_of_ramp=True, **options):
    """seeded_run with a fresh make_state_filter(kind, **options) and the sensors it reads:
    (model, result, filter, SensorEmulator, kind chosen, lift-off fraction). The filter is told
    of the scenario's start-up ramp, as the estimator node tells it (a UKF's sea noise follows
    it), unless ``told_of_ramp`` is False."""
    run = seeded_run(vessel, duration, seed)
    filt, sensors, chosen, fraction = trial_filter(run, kind, told_of_ramp, **options)
    return run.model, run.result, filt, sensors, chosen, fraction


def filtered_run(vessel, duration, kind, seed=None):
    """A seeded core run of one CASES vessel through make_state_filter(kind): (model, result,
    OfflineRun, kind chosen, lift-off fraction, seconds per filter step)."""
    import time
    model, result, filt, sensors, chosen, fraction = scenario_filter(vessel, duration, kind,
                                                                     seed)
    start = time.perf_counter()
    out = sf.run_filter_offline(filt, result, sensors)
    per_step = (time.perf_counter() - start) / len(result.t)
    return model, result, out, chosen, fraction, per_step


def test_ukf_selected_where_contacts_lift_off_and_tracks_a_near_linear_vessel():
    from sealab_ros.core import state_ukf
    # The choice: the design sea's linear response has the skids dry (sealab at cruise).
    # The rescue catamaran's contacts lift off at times but stay mostly wet: the linear filter
    # (its sea model fitted to the residual); the UKF was worse there or not buildable.
    for vessel, expected in (('fridsma_cabin', 'kf'), ('sealab_three_wing', 'ukf'),
                             ('default', 'kf'), ('rescue_impact_large_heave', 'kf'),
                             ('rescue_measured_in', 'kf')):
        scenario, sea = CASES.get(vessel, (vessel, None))
        sc = load_scenario(scenario)
        sc = dataclasses.replace(sc, duration=20.0,
                                 **({'sea': {**sc.sea, **sea}} if sea else {}))
        model = sc.model()
        _, u, ud, _ = design_sea_record(sc, model)
        fraction = state_ukf.lift_off_fraction(model, u, ud, sc.internal_dt)
        chosen = 'ukf' if fraction > state_ukf.LIFT_OFF_FRACTION else 'kf'
        print(f'\n{vessel}: lift-off fraction {fraction:.3f} -> {chosen}')
        assert chosen == expected
    # On the rescue catamaran (contacts wet) the UKF is the linear filter's equal, and dearer.
    model, result, out, _, _, ukf_cost = filtered_run('rescue_catamaran', 8.0, 'ukf')
    _, _, kf_out, _, _, kf_cost = filtered_run('rescue_catamaran', 8.0, 'kf')
    cabin = model.dof_index('platform.heave')
    err, kf_err = out.rms_error(cabin, 3.0), kf_out.rms_error(cabin, 3.0)
    rms = float(np.std(result.q[result.t >= 3.0, cabin]))
    print(f'rescue, 8 s: UKF ({out.filter.dim_x} states) heave rms error {err * 1e3:.1f} mm, '
          f'KF ({kf_out.filter.dim_x}) {kf_err * 1e3:.1f} mm of {rms * 1e3:.1f} mm; '
          f'{ukf_cost * 1e6:.0f} us/step vs {kf_cost * 1e6:.0f} us/step (with the offline '
          f'NEES bookkeeping)')
    assert np.all(np.isfinite(out.x))
    assert err < 0.5 * rms
    assert ukf_cost > kf_cost
    # In the default scenario (Hs 0.42 m: contacts dry 49 % of the linear response's time) the
    # UKF is no better than the linear filter at 3-4 times its cost (30 s, seeds 1-3, after
    # 10 s: 13.0 against 15.2 mm on average; 42.7 mm before its update drew its points with the
    # process noise, 62.2 mm before it read the sea's rate roughness as noise of the contact
    # readings), so the linear filter stays (LIFT_OFF_FRACTION).
    errors = {}
    for kind in ('kf', 'ukf'):
        model, result, out = default_scenario_run(kind, 15.0)
        errors[kind] = out.rms_error(model.dof_index('platform.heave'), 5.0)
    print(f'default scenario, 15 s: heave rms error KF {errors["kf"] * 1e3:.1f} mm, UKF '
          f'{errors["ukf"] * 1e3:.1f} mm')
    assert errors['ukf'] > 0.75 * errors['kf']


def default_scenario_run(kind, duration):
    """The default scenario through make_state_filter(kind), offline: (model, result, run)."""
    model, result, filt, sensors, _, _ = scenario_filter('default', duration, kind)
    return model, result, sf.run_filter_offline(filt, result, sensors)


@pytest.mark.xfail(strict=True, reason='UKF on sealab_three_wing at cruise: stable (30 s, '
                   'seed 3, after 10 s: NEES 66 of dim 20, NIS 5.59 of dim 7), but the '
                   'absolute heave is off by a few mm (heave rms error 5.9 mm of 5.1 mm in the '
                   'first 6 s, the sea ramping in, 7.3 mm not told of the ramp; 5.0 mm after '
                   '10 s of 30) with its variance far below that: the sea under the skids is '
                   'known only while they are wet')
def test_ukf_tracks_sealab_three_wing_with_skids_lifting_off():
    model, result, out, chosen, _, per_step = filtered_run('sealab_three_wing', 6.0, 'auto')
    assert chosen == 'ukf'
    cabin = model.dof_index(model.spec.cabin + '.heave')
    err = out.rms_error(cabin, 3.0)
    rms = float(np.std(result.q[result.t >= 3.0, cabin]))
    print(f'\nsealab UKF: heave rms error {err * 1e3:.1f} mm of {rms * 1e3:.1f} mm, '
          f'{per_step * 1e6:.0f} us/step')
    assert err < 0.3 * rms


def test_ukf_reads_the_imus_through_their_anti_alias_filter_and_clip():
    """At the true state (motion, sea at the probes, biases, sensor terms, and the anti-alias
    states run over the true element output) the UKF's readings are the emulated IMUs' to
    their noise, skids slamming past the full scale included; the moment expansion of the
    linear filter is off by hundreds of sigmas on the hull z and more on the skids."""
    from sealab_ros.core import state_ukf
    sc, model, result, dt, mounts, design_u, design_ud = seeded_run('sealab_three_wing', 6.0)
    sensors = sf.SensorEmulator(model, 1.0 / dt, mounts, sc.imu_preset, seed=sc.seed,
                                stroke_noise_std=sc.stroke_noise_std)
    readings, strokes = sensors.read_record(result)
    N, n, p = len(result.t), model.n, model.n_probes
    ratios = {}
    for states in (True, False):
        filt, _, _ = state_ukf.make_state_filter(
            model, dt, design_u, design_ud, sc.internal_dt, kind='ukf', mounts=mounts,
            imu=sc.imu_preset, stroke_noise_std=sc.stroke_noise_std, antialias_states=states,
            antialias_noise=False)   # R the whole output noise: the readings are the same
        X = np.zeros((N, filt.dim_x))
        X[:, :n], X[:, n:2 * n] = result.q, result.v
        X[:, filt.slice_u], X[:, filt.slice_ud] = result.inputs[:, :p], result.input_rates[:, :p]
        bias = sensors.bias_truth(N)
        X[:, filt.slice_accel_bias.start:filt.slice_gyro_bias.stop] = np.column_stack(
            [bias[m][0][:, a] for m, a in filt.accel_channels]
            + [bias[m][1][:, a] for m, a in filt.gyro_channels])
        X[:, filt._term_col] = sensors.sensor_error_truth(filt)
        if states:
            v = filt.element_output(X)
            S = np.zeros((N, filt.n_imu_rows, filt.aa_order))
            S[0] = v[0][:, None] * filt.aa_steady
            for k in range(N - 1):
                S[k + 1] = S[k] @ filt.aa_A.T + v[k][:, None] * filt.aa_B
            X[:, filt.slice_aa] = S.reshape(N, -1)
        measured = np.array([filt.measurement_vector(
            {m: (readings[m][0][k], readings[m][1][k]) for m in mounts}, strokes[k])[0]
            for k in range(N)])
        residual = (measured - filt.readings(X))[:, :filt.n_imu_rows]
        ratios[states] = np.sqrt(np.mean(residual[10:] ** 2, axis=0) / np.diag(filt.R)[
            :filt.n_imu_rows])
    channels = [f'{m}.{sf.AXES[a]}' for m, a in filt.accel_channels] + [
        f'{m}.w{sf.AXES[a]}' for m, a in filt.gyro_channels]
    print('\nIMU residual at the truth / sqrt(R), anti-alias states: '
          + ', '.join(f'{c} {r:.2f}' for c, r in zip(channels, ratios[True]))
          + '; moment expansion: '
          + ', '.join(f'{c} {r:.0f}' for c, r in zip(channels, ratios[False])))
    peak = max(np.abs(readings[m][0][:, 2]).max() for m in mounts if m.startswith('skid'))
    assert peak >= 0.999 * sensors.imus[mounts[0]].accel_spec.full_scale   # slams clip
    assert np.all(ratios[True] < 1.2), ratios[True]
    assert ratios[False][1] > 50.0 and np.all(ratios[False][2:4] > 1000.0)   # hull z, skids


def test_ukf_considers_the_scale_factors():
    """The unscented update never corrects a scale factor (Schmidt): estimate 0, prior kept;
    the cross-axis terms are corrected."""
    model, result, out, _, _, _ = filtered_run('rescue_catamaran', 3.0, 'ukf')
    filt = out.filter
    terms = filt.accel_sensor_terms + filt.gyro_sensor_terms
    diagonal = np.array([a == j for _, a, j in terms])
    cols = filt._term_col
    assert set(filt.considered_states.tolist()) == set(cols[diagonal].tolist())
    prior = np.concatenate([filt.accel_term_std, filt.gyro_term_std])
    std = np.sqrt(np.diag(filt.kf.P)[cols])
    assert np.all(np.abs(out.x[:, cols[diagonal]]) < 1e-15)   # round-off of the mean
    np.testing.assert_allclose(std[diagonal], prior[diagonal], rtol=1e-6)
    assert np.all(std[~diagonal] < 0.9 * prior[~diagonal])


def test_stroke_rate_in_bow_seas_sees_the_roll_lever_arm():
    """The heave filter's known weakness: in bow seas the cabin roll is not in its stroke."""
    model, result, out = consistency_run('rescue_catamaran')
    filt = out.filter
    sel = result.t >= SETTLE
    rates = out.x[:, filt.slice_v] @ model.sus_G.T
    new_err = np.sqrt(np.mean((rates[sel, 0] - result.stroke_rate[sel, 0]) ** 2))
    # The old filter on the same sensors: cabin and left-pontoon IMUs, the left stroke.
    sensors = sf.SensorEmulator(model, 1.0 / filt.dt, filt.mounts, 'mems_16g', seed=1,
                                stroke_noise_std=0.001)
    readings, strokes = sensors.read_record(result)
    heave = HeaveFilter(filt.dt, 0.1, 0.001, 0.5, gravity=model.gravity)
    old = np.array([(heave.step(t, readings['platform_imu'][0][k, 2],
                                readings['pontoon_left_imu'][0][k, 2], strokes[k, 0]),
                     heave.stroke_rate)[1] for k, t in enumerate(result.t)])
    old_err = np.sqrt(np.mean((old[sel] - result.stroke_rate[sel, 0]) ** 2))
    print(f'\nstroke rate rms error in bow seas: state filter {new_err * 1e3:.1f} mm/s, '
          f'heave filter {old_err * 1e3:.1f} mm/s (stroke rate rms '
          f'{np.std(result.stroke_rate[sel, 0]) * 1e3:.0f} mm/s)')
    assert new_err < 0.5 * old_err


def test_dropout_predicts_only_and_covariance_grows():
    sc, model, result, filt, sensors = setup('fridsma_regular_head', duration=20.0)
    drop = (result.t >= 10.0) & (result.t < 11.0)
    out = sf.run_filter_offline(filt, result, sensors, drop=drop)
    cabin = model.dof_index('cabin.heave')
    var = out.variances[:, list(out.checked).index(cabin)]
    gap = np.flatnonzero(drop)
    assert np.all(out.nis_dim[gap] == 0)
    assert np.all(np.diff(var[gap]) > 0)          # predict only: the covariance grows
    # A 1 s outage of every sensor: the growth is the process model's (8.9x here; the
    # fitted regular-sea resonator brings little new force per step).
    assert var[gap[-1]] > 5 * var[gap[0] - 1]
    after = gap[-1] + 200                          # 1 s after the gap: fused again,
    assert var[after] < 1.5 * var[gap[0] - 1]      # back near its level before the gap
    err = np.abs(out.x[:, cabin] - result.q[:, cabin])
    print(f'\ndropout of 1 s: cabin heave std {np.sqrt(var[gap[0] - 1]) * 1e3:.2f} mm before, '
          f'{np.sqrt(var[gap[-1]]) * 1e3:.2f} mm at its end, {np.sqrt(var[after]) * 1e3:.2f} mm '
          f'1 s later; error at its end {err[gap[-1]] * 1e3:.2f} mm, max after 1 s '
          f'{err[after:].max() * 1e3:.2f} mm')
    assert err[gap[-1]] < 3.0 * np.sqrt(var[gap[-1]])
    assert err[after:].max() < 5e-3

    # Through the stamp bookkeeping the node uses: a lost IMU message is predict-only.
    filt.reset()
    est = HeaveEstimator(filt, 5_000_000, max_wait_periods=1)
    readings, strokes = sensors.read_record(result)
    answered = []
    for k in range(40):
        stamp = k * 5_000_000
        for mount in filt.mounts:
            if not (mount == 'cabin_imu' and k == 20):
                answered += est.add(stamp, mount, (readings[mount][0][k],
                                                   readings[mount][1][k])) or []
        answered += est.add(stamp, 'stroke', strokes[k]) or []
    answered += est.flush_all()
    assert [e.stamp_ns for e in answered] == [k * 5_000_000 for k in range(40)]
    assert est.counts['predict_only'] == 1 and est.counts['dropped'] == 1
    assert answered[20].missing == ('cabin_imu',)
    assert answered[20].strokes.shape == (2,)


# -- the damping commanded, at the graph's slower control rates ---------------------------------

def _two_imu_case(rate, damping, duration=10.0):
    """The default scenario at ``rate`` Hz, platform and left-pontoon IMUs (as the lossy graph
    run of test_faults), the plant and the filter both at the constant ``damping``."""
    sc = load_scenario('default')
    sc = dataclasses.replace(sc, duration=duration, control_rate=rate, output_rate=rate,
                             imus=['platform_imu', 'pontoon_left_imu'])
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    c = np.full(model.n_suspensions, damping)
    result = simulate(model, t, u, ud, output_every=sc.control_every, damping=c)
    dt = sc.control_every * sc.internal_dt
    sigma, w0 = sf.disturbance_from_record(model, u, ud, sc.internal_dt)
    filt = sf.StateFilter(model, dt, sigma, w0, mounts=sc.imus, imu=sc.imu_preset,
                          stroke_noise_std=sc.stroke_noise_std)
    sensors = sf.SensorEmulator(model, 1.0 / dt, sc.imus, sc.imu_preset, seed=sc.seed,
                                stroke_noise_std=sc.stroke_noise_std,
                                stroke_range=(filt.stroke_low, filt.stroke_high))
    return model, result, filt, sensors


@pytest.mark.parametrize('rate, damping', [(50.0, 500.0), (50.0, 600.0), (200.0, 40.0)])
def test_damping_away_from_nominal_keeps_the_filter_stable(rate, damping):
    """The damping used to be a 'known input' -G^T (c - c_nom) G q' at the estimate, outside
    the gain's design: at 500 N s/m and 50 Hz (the lossy graph run) that estimator loop had a
    spectral radius of 1.17 and the heave reached 1e37 m in 10 s; at 40 N s/m and 200 Hz 1.22.
    With C(c) in F, Q and H it tracks the truth."""
    model, result, filt, sensors = _two_imu_case(rate, damping)
    out = sf.run_filter_offline(filt, result, sensors)
    cabin = model.dof_index('platform.heave')
    sel = result.t >= 3.0
    err = out.rms_error(cabin, 3.0)
    rms = float(np.std(result.q[sel, cabin]))
    stroke_err = float(np.sqrt(np.mean((out.x[sel, :model.n] @ model.sus_G[0]
                                        - result.stroke[sel, 0]) ** 2)))
    print(f'\n{rate:g} Hz, {damping:g} N s/m: cabin heave rms error {err * 1e3:.1f} mm of '
          f'{rms * 1e3:.1f} mm, stroke {stroke_err * 1e3:.2f} mm of '
          f'{np.std(result.stroke[sel, 0]) * 1e3:.1f} mm')
    assert np.all(np.isfinite(out.x))
    assert err < 0.3 * rms
    assert stroke_err < 0.2 * np.std(result.stroke[sel, 0])


# -- safety net ----------------------------------------------------------------------------------

def test_fault_tells_a_diverged_or_non_finite_filter():
    sc = load_scenario('default')
    model = sc.model()
    filt = sf.StateFilter(model, 0.005, np.full(model.n, 100.0), 3.0)
    assert filt.fault() is None
    # 100 x the 0.3 m stroke range of the rescue catamaran.
    assert filt.absurd_displacement == pytest.approx(30.0)
    cabin = model.dof_index('platform.heave')
    filt.kf.x[cabin, 0] = 29.0
    assert filt.fault() is None
    filt.kf.x[cabin, 0] = 31.0
    assert 'q:platform.heave = 31' in filt.fault()
    filt.reset()
    filt.kf.x[model.dof_index('platform.roll'), 0] = 1.5
    assert 'q:platform.roll' in filt.fault()
    filt.reset()
    filt.kf.P[3, 3] = np.inf
    assert filt.fault().startswith('non-finite')
    filt.reset()
    filt.kf.x[filt.slice_d.start, 0] = np.nan
    assert 'd:platform.heave' in filt.fault()
    filt.reset()
    assert filt.fault() is None


def _through_estimator(filt, readings, strokes, n, scale=None):
    """Feed n steps of SensorEmulator readings and strokes through HeaveEstimator(filt), as
    state_estimator does, the accelerometer reading of (step, mount) times scale(k, mount):
    (estimator, estimates answered, faults told (stamp, reason), period in ns)."""
    faults = []
    period_ns = int(round(filt.dt * 1e9))
    est = HeaveEstimator(filt, period_ns, 2, on_fault=lambda s, r: faults.append((s, r)))
    answered = []
    for k in range(n):
        stamp = k * period_ns
        for mount in filt.mounts:
            f = readings[mount][0][k] * (scale(k, mount) if scale else 1.0)
            answered += est.add(stamp, mount, (f, readings[mount][1][k])) or []
        answered += est.add(stamp, 'stroke', strokes[k]) or []
    answered += est.flush_all()
    return est, answered, faults, period_ns


def test_estimator_resets_a_corrupted_filter_and_never_returns_its_estimate():
    """A corrupting input through the node's bookkeeping (HeaveEstimator, as state_estimator
    feeds it): one finite but absurd IMU reading (1e200 m/s^2: it passes the NaN check). The
    filter leaves it out as beyond the IMU's full scale; told no full scale, it fuses it and
    is wrecked, and the safety net resets it, counts it, reports why, and goes on tracking."""
    model, result, filt, sensors = _two_imu_case(50.0, 294.0, duration=12.0)
    readings, strokes = sensors.read_record(result)
    cabin = model.dof_index('platform.heave')
    bad_at = 150
    # The filter knows the IMU's full scale and leaves the reading out; told none (inf), it
    # fuses it, and without the net the reading corrupts the filter.
    probe = sf.StateFilter(filt.model, filt.dt, filt.sea_force_std, filt.wave_frequency,
                           mounts=filt.mounts, imu=filt.imu,
                           stroke_noise_std=filt.stroke_noise_std)
    for full_scale in (probe.full_scale.copy(), np.full_like(probe.full_scale, np.inf)):
        probe.full_scale = full_scale
        probe.reset()
        for k in range(bad_at + 1):
            f = readings['platform_imu'][0][k] * (1e200 if k == bad_at else 1.0)
            probe.step(result.t[k], {'platform_imu': (f, readings['platform_imu'][1][k]),
                                     'pontoon_left_imu': (readings['pontoon_left_imu'][0][k],
                                                          readings['pontoon_left_imu'][1][k])},
                       strokes[k])
        if np.isfinite(full_scale).all():
            rows = sum(mount == 'platform_imu' for mount, _ in probe.accel_channels)
            assert probe.fault() is None and probe.out_of_range_readings == rows
    assert probe.fault() is not None
    filt.full_scale = np.full_like(filt.full_scale, np.inf)

    est, answered, faults, period_ns = _through_estimator(
        filt, readings, strokes, len(result.t),
        scale=lambda k, mount: 1e200 if (k == bad_at and mount == 'platform_imu') else 1.0)
    assert est.counts['filter_resets'] == 2   # the step, then the fresh filter on that reading
    assert len(faults) == 2 and all(s == bad_at * period_ns for s, _ in faults)
    assert 'absurd' in faults[0][1] or 'non-finite' in faults[0][1]
    stamps = [e.stamp_ns for e in answered]
    assert bad_at * period_ns not in stamps                       # no estimate for it
    assert stamps == [k * period_ns for k in range(len(result.t)) if k != bad_at]
    limit = filt.absurd_displacement
    for e in answered:
        assert np.all(np.isfinite(e.x)) and np.all(np.isfinite(e.P))
        assert abs(e.x[cabin]) < limit
    # Tracking again after the reset: the stroke at once, the absolute heave (observed only
    # through the slow drift-force model) within a few seconds.
    t = np.array(stamps) * 1e-9
    x = np.array([e.x[cabin] for e in answered])
    s = np.array([e.strokes[0] for e in answered])
    truth = np.interp(t, result.t, result.q[:, cabin])
    stroke_truth = np.interp(t, result.t, result.stroke[:, 0])
    soon = (t > result.t[bad_at] + 0.5) & (t < result.t[bad_at] + 3.0)
    later = t > result.t[bad_at] + 4.0
    heave_err = np.sqrt(np.mean((x[later] - truth[later]) ** 2))
    stroke_err = np.sqrt(np.mean((s[soon] - stroke_truth[soon]) ** 2))
    print(f'\nafter the reset: stroke rms error {stroke_err * 1e3:.2f} mm (0.5-3 s), cabin heave '
          f'{heave_err * 1e3:.1f} mm of {np.std(truth[later]) * 1e3:.1f} mm (from 4 s)')
    assert stroke_err < 0.2 * np.std(stroke_truth[soon])
    assert heave_err < 0.3 * np.std(truth[later])


@pytest.mark.parametrize('error', [np.linalg.LinAlgError('Singular matrix'),
                                   FloatingPointError('overflow')])
def test_a_step_that_raises_is_a_fault_not_a_crash(error):
    """A filter step that raises a linear-algebra or floating-point error (a singular
    innovation covariance: filterpy inverts S, the UKF solves with it) leaves the filter half
    updated. The node's bookkeeping takes it as a fault: reset, counted, reported with the
    error, and the fresh filter fuses that stamp; every other stamp is answered as before."""
    model, result, filt, sensors = _two_imu_case(50.0, 294.0, duration=3.0)
    readings, strokes = sensors.read_record(result)
    bad_at = 100
    step = filt.step

    def failing_step(t, imu=None, strokes=None, calls=[0]):
        if abs(t - result.t[bad_at]) < 1e-9 and not calls[0]:
            calls[0] += 1
            filt.kf.x[:] = 1.0e3          # half-updated when it raised
            raise error
        return step(t, imu, strokes)
    filt.step = failing_step
    est, answered, faults, period_ns = _through_estimator(filt, readings, strokes,
                                                          len(result.t))
    assert est.counts['filter_resets'] == 1
    assert faults == [(bad_at * period_ns, f'step failed: {type(error).__name__}: {error}')]
    assert [e.stamp_ns for e in answered] == [k * period_ns for k in range(len(result.t))]
    for e in answered:                     # none carries the half-updated 1e3
        assert np.all(np.isfinite(e.x)) and np.all(np.abs(e.x[:2 * model.n]) < 10.0)


@pytest.mark.ros
def test_state_estimator_node_resets_and_never_publishes_a_corrupted_estimate(
        tmp_path, monkeypatch):
    """The node's own safety net: the same corrupting reading through StateEstimator's input
    callbacks (in-process, one rclpy context on a test domain): the filter is reset, counted in
    'filter_resets' (WARN), the offending state logged once in full, and nothing non-finite or
    absurd is published."""
    import rclpy
    from sensor_msgs.msg import Imu
    from diagnostic_msgs.msg import DiagnosticStatus
    from ros_test_utils import next_domain_id, ros_env, use_dds_env
    from sealab_ros.nodes import state_estimator as node_module
    from sealab_ros.nodes.topics import joint_state

    use_dds_env(monkeypatch, ros_env(next_domain_id(), log_dir=tmp_path))
    sc = load_scenario('default')
    sc = dataclasses.replace(sc, duration=2.0)
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    result = simulate(model, t, u, ud, output_every=sc.control_every)
    dt = sc.control_every * sc.internal_dt
    mounts = list(sc.imus)
    sensors = sf.SensorEmulator(model, 1.0 / dt, mounts, sc.imu_preset, seed=sc.seed,
                                stroke_noise_std=sc.stroke_noise_std)
    readings, strokes = sensors.read_record(result)
    period_ns = int(round(dt * 1e9))
    bad_at = 200

    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '-p', 'scenario:=default'])
    node = None
    try:
        node = _make_node(node_module, context)
        warnings = []

        class Logger:
            def __init__(self, real):
                self.real = real

            def warning(self, message, **kwargs):
                warnings.append((message, kwargs))

            def __getattr__(self, name):
                return getattr(self.real, name)
        logger = Logger(node.get_logger())
        node.get_logger = lambda: logger
        # Told the IMU's full scale the filter leaves 1e200 out (test_estimator_resets_...);
        # told none, the reading reaches it and the safety net is what stops it.
        node.filter.full_scale = np.full_like(node.filter.full_scale, np.inf)
        published = []
        node.odom_pub.publish = published.append
        for k in range(len(result.t)):
            stamp = to_time(k * period_ns)
            for mount in mounts:
                msg = Imu()
                msg.header.stamp = stamp
                a = readings[mount][0][k] * (1e200 if (k == bad_at and mount == 'platform_imu')
                                             else 1.0)
                (msg.linear_acceleration.x, msg.linear_acceleration.y,
                 msg.linear_acceleration.z) = (float(v) for v in a)
                (msg.angular_velocity.x, msg.angular_velocity.y,
                 msg.angular_velocity.z) = (float(v) for v in readings[mount][1][k])
                node.on_imu(mount, msg)
            node.on_stroke(joint_state(stamp, list(model.suspension_names),
                                       position=[float(v) for v in strokes[k]]))
        assert node.diagnostics.count('filter_resets') == 2
        status = node.diagnostics.status()
        assert status.level == DiagnosticStatus.WARN and 'filter_resets +2' in status.message
        # Logged in full the first time (the offending states), the second throttled.
        assert len(warnings) == 2
        assert 'absurd estimate' in warnings[0][0] or 'non-finite' in warnings[0][0]
        assert 'q:platform.heave' in warnings[0][0] and not warnings[0][1]
        assert warnings[1][1].get('throttle_duration_sec') == 5.0
        stamps = [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in published]
        assert stamps == [k * period_ns for k in range(len(result.t)) if k != bad_at]
        limit = node.filter.absurd_displacement
        for m in published:
            assert np.all(np.isfinite(m.pose.covariance)) and abs(m.pose.pose.position.z) < limit
            assert math.isfinite(m.twist.twist.linear.z)
        cabin = model.dof_index('platform.heave')
        z = np.array([m.pose.pose.position.z for m in published])[-100:]
        assert np.sqrt(np.mean((z - result.q[-100:, cabin]) ** 2)) < 0.05
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def to_time(stamp_ns):
    from builtin_interfaces.msg import Time
    return Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)


@pytest.mark.parametrize('scenario, semi_active, model', [
    ('fridsma_regular_head', False, 'moment expansion'),   # passive
    ('fridsma_skyhook', True, 'states'),                  # a semi-active law
])
def test_state_estimator_node_models_the_imu_filters_as_states_under_a_semi_active_law(
        tmp_path, monkeypatch, scenario, semi_active, model):
    import rclpy
    from ros_test_utils import next_domain_id, ros_env, use_dds_env
    from sealab_ros.nodes import state_estimator as node_module

    use_dds_env(monkeypatch, ros_env(next_domain_id(), log_dir=tmp_path))
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '-p', f'scenario:={scenario}'])
    node = None
    try:
        node = _make_node(node_module, context)
        assert node.params['semi_active'] is semi_active
        assert node.filter.antialias_states is semi_active
        assert node.diagnostics._values['imu_filter_model'] == model
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.shutdown(context=context)


def _make_node(node_module, context):
    """A StateEstimator on ``context`` (rclpy's Node takes the context as a keyword)."""
    import rclpy.node

    original = rclpy.node.Node.__init__

    def init(self, name, *args, **kwargs):
        kwargs.setdefault('context', context)
        original(self, name, *args, **kwargs)
    rclpy.node.Node.__init__ = init
    try:
        return node_module.StateEstimator()
    finally:
        rclpy.node.Node.__init__ = original


def test_start_up_from_rest_keeps_the_biases_out_of_the_absolute_heave():
    """A run from rest (the sea ramps in): the 'rest' prior (sea force zero) puts the first
    readings' offset into the accelerometer biases; the stationary prior splits it with the
    sea force and the share integrates into the absolute heave. 7 s, default scenario."""
    sc = load_scenario('default')
    model = sc.model()
    _, u_full, ud_full, _ = design_sea_record(sc, model)
    short = dataclasses.replace(sc, duration=7.0)
    t, u, ud, _ = sea_record(short, model)
    result = simulate(model, t, u, ud, output_every=short.control_every)
    dt = sc.control_every * sc.internal_dt
    sea = sf.sea_model_from_record(model, u_full, ud_full, sc.internal_dt)
    cabin = model.dof_index('platform.heave')
    errors = {}
    for initial in sf.INITIAL_PRIORS:
        filt = sf.StateFilter(model, dt, sea.force_std, sea.frequency, mounts=sc.imus,
                              imu=sc.imu_preset, stroke_noise_std=sc.stroke_noise_std,
                              wave_damping_ratio=sea.damping_ratio, initial=initial)
        sensors = sf.SensorEmulator(model, 1.0 / dt, sc.imus, sc.imu_preset, seed=sc.seed,
                                    stroke_noise_std=sc.stroke_noise_std,
                                    stroke_range=(filt.stroke_low, filt.stroke_high))
        out = sf.run_filter_offline(filt, result, sensors)
        errors[initial] = out.rms_error(cabin)
    motion = float(np.std(result.q[:, cabin]))
    print(f'\n7 s from rest: cabin heave rms error {errors["rest"] * 1e3:.1f} mm (rest prior), '
          f'{errors["stationary"] * 1e3:.1f} mm (stationary prior) of {motion * 1e3:.1f} mm')
    assert errors['rest'] < errors['stationary']
    assert errors['rest'] < 0.25 * motion


def test_a_filter_whose_innovations_run_away_reports_a_fault():
    """fault() reads the innovations too: readings gone mad (white 30 m/s^2 on every
    accelerometer from 3 s) keep the median NIS over DIVERGENCE_WINDOW far beyond its rows
    with every state still finite and within its bounds, from half the window on (the
    median: not the first wild reading); the clean part raises nothing."""
    model, result, filt, sensors, _, _ = scenario_filter('default', 5.0, 'kf')
    mounts = filt.mounts
    dt = filt.dt
    readings, strokes = sensors.read_record(result)
    rng = np.random.default_rng(3)
    onset = 3.0
    faults = []
    for k, tk in enumerate(result.t):
        imu = {}
        for m in mounts:
            accel, gyro = readings[m][0][k], readings[m][1][k]
            if tk >= onset:
                accel = accel + rng.normal(0.0, 30.0, np.shape(accel))
            imu[m] = (accel, gyro)
        filt.step(tk, imu, strokes[k])
        faults.append(filt.fault())
    clean = result.t < onset
    assert not any(faults[k] for k in np.flatnonzero(clean)), [f for f in faults if f][:1]
    first = next(k for k, f in enumerate(faults) if f)
    print(f'\nfirst fault {result.t[first] - onset:.2f} s after the onset: {faults[first]}')
    assert faults[first].startswith('diverged: median NIS')
    assert 0.4 * sf.DIVERGENCE_WINDOW <= result.t[first] - onset <= 0.5 * sf.DIVERGENCE_WINDOW \
        + 2 * dt
    assert np.all(np.isfinite(filt.state_vector))


def test_the_ukf_diverging_on_the_impact_sea_is_a_fault():
    """The case that set DIVERGENCE_NIS_RATIO: filter:=ukf on the 0.8 Hz large-heave impact
    sea tracks for a few seconds, drifts off (0.5 m by 9 s) and diverges (the median NIS 6e3
    at 20.5 s; at 7.7 s before it read the sea's rate roughness as noise) with its heave still
    below the absurd bound; fault() says so, so the node resets it and publishes no such
    estimate."""
    # Not told of the ramp, the case the ratio was set on. Told of it, as the node runs it,
    # the UKF is caught at 8.96 s by the absurd bound instead (roll -1.49 rad, std 9e-5).
    model, result, filt, sensors, _, _ = scenario_filter('rescue_impact_large_heave', 22.0,
                                                         'ukf', told_of_ramp=False)
    mounts = filt.mounts
    readings, strokes = sensors.read_record(result)
    cabin = model.dof_index('platform.heave')
    fault_at = None
    for k, tk in enumerate(result.t):
        filt.step(tk, {m: (readings[m][0][k], readings[m][1][k]) for m in mounts}, strokes[k])
        reason = filt.fault()
        if reason:
            fault_at = tk
            break
    assert fault_at is not None, 'the UKF no longer diverges here: revisit the docs and bound'
    error = abs(filt.state_vector[cabin] - result.q[k, cabin])
    print(f'\nUKF on the impact sea: fault at {fault_at:.2f} s, heave error {error:.2f} m: '
          f'{reason}')
    assert reason.startswith('diverged: median NIS'), reason
    assert fault_at > 3.0


def test_probe_rate_roughness_is_the_rate_a_step_mean_does_not_hold():
    """probe_sea_model's roughness: the std of u'(t) - (u(t) - u(t - lag)) / lag. Of a wave
    A sin(w t) it is A w |1 - (1 - exp(-i w lag)) / (i w lag)| / sqrt(2) (the step mean lags
    by half a step); a fast one with whole periods in a step is all roughness, its rate std
    a Omega / sqrt(2) (five samples a period, equally spaced phases)."""
    from sealab_ros.core import state_ukf
    model = load_scenario('sealab_cruise').model()
    dt, lag = 0.001, 0.005
    t = np.arange(0.0, 20.0, dt)
    slow_w, fast_w, fast_a = 7.0, 2.0 * math.pi * 200.0, 0.002
    u = np.zeros((len(t), model.n_inputs))
    ud = np.zeros_like(u)
    for p in range(model.n_probes):
        phase = 0.3 * p
        u[:, p] = 0.1 * np.sin(slow_w * t + phase)
        ud[:, p] = 0.1 * slow_w * np.cos(slow_w * t + phase)
    _, _, _, slow = state_ukf.probe_sea_model(model, u, ud, dt, lag)
    wl = slow_w * lag
    lagging = abs(1.0 - (1.0 - np.exp(-1j * wl)) / (1j * wl))
    np.testing.assert_allclose(slow, 0.1 * slow_w * lagging / math.sqrt(2.0), rtol=0.01)
    assert np.all(slow < 0.02 * 0.1 * slow_w)
    u[:, :model.n_probes] += fast_a * np.sin(fast_w * t)[:, None]
    ud[:, :model.n_probes] += fast_a * fast_w * np.cos(fast_w * t)[:, None]
    std, _, _, rough = state_ukf.probe_sea_model(model, u, ud, dt, lag)
    np.testing.assert_allclose(rough, np.hypot(fast_a * fast_w / math.sqrt(2.0), slow),
                               rtol=0.01)
    with pytest.raises(InputError, match='sea record'):
        state_ukf.probe_sea_model(model, u[:10], ud[:10], dt, lag)


def test_the_rate_roughness_is_noise_of_a_wet_contacts_readings():
    """Each skid accelerometer reads its contact's damping times the probe's rate roughness
    per unit force of the skid; the keels reach the hull z. The noise counts in proportion to
    the sigma points in which the contact is wet, and the filter is better for it."""
    from sealab_ros.core import state_ukf
    run = seeded_run('sealab_three_wing', 20.0, seed=3)
    sc, model, result, dt, mounts, design_u, design_ud = run
    trials = {label: trial_filter(run, 'ukf', told_of_ramp=False, **options)[:2]
              for label, options in (('rough', {}), ('exact', {'probe_roughness': 0.0}))}
    filters = {label: filt for label, (filt, _) in trials.items()}
    filt = filters['rough']
    assert np.all(filt.probe_roughness > 2.0)          # m/s, the short waves at 25 m/s
    damping = model.con_c0 + model.con_c_u * model.reference_speed
    for row, (mount, axis) in enumerate(filt.accel_channels):
        kin = model.mounts[mount]
        vector = (kin.surge_q, kin.sway_q, kin.vertical_q)[axis]
        for j in range(len(model.contact_names)):
            per_force = abs(vector @ model.M_inv @ model.con_G[j])
            expected = per_force * damping[j] * filt.probe_roughness[j]
            assert filt._rough_gain[row, j] == pytest.approx(expected, rel=1e-9, abs=1e-12)
    skid = [k for k, (m, a) in enumerate(filt.accel_channels) if m == 'skid_front_imu'][0]
    assert filt._rough_gain[skid, 0] > 30.0            # m/s^2 at the sensing element
    assert np.all(filt._rough_gain[len(filt.accel_channels):] == 0.0)   # gyros
    x = np.zeros((2, filt.dim_x))
    x[1, model.dof_index('skid_front.heave')] = 0.5     # lifted clear of the water
    x[1, model.dof_index('skid_rear.heave')] = 0.5
    wet = filt.contacts_wet(x)
    assert wet[0, :2].all() and not wet[1, :2].any()
    both = filt.roughness_variance(x, np.array([0.5, 0.5]))
    np.testing.assert_allclose(both[skid], 0.5 * filt._rough_gain[skid, 0] ** 2)
    assert filt.roughness_variance(x[1:], np.ones(1))[skid] == 0.0
    assert not np.any(filters['exact']._rough_gain)
    with pytest.raises(InputError, match='probe_roughness'):
        state_ukf.make_state_filter(model, dt, design_u, design_ud, sc.internal_dt, kind='ukf',
                                    mounts=mounts, imu=sc.imu_preset, probe_roughness=[1.0, 2.0])
    with pytest.raises(InputError, match='probe_roughness'):
        state_ukf.make_state_filter(model, dt, design_u, design_ud, sc.internal_dt, kind='ukf',
                                    mounts=mounts, imu=sc.imu_preset, probe_roughness=-1.0)
    # Over the same run (seed 3, 5 kn, after 8 s) the filter that reads the roughness as
    # noise is the better one, in the heave, the heave rate and its consistency.
    cabin = model.dof_index(model.spec.cabin + '.heave')
    figures = {}
    for label, (f, sensors) in trials.items():
        out = sf.run_filter_offline(f, result, sensors)
        sel = result.t >= 8.0
        figures[label] = (out.rms_error(cabin, 8.0), out.rms_error(model.n + cabin, 8.0),
                          float(out.nees[sel].mean()))
    print(f'\nsealab 5 kn, 20 s: heave error, rate error, NEES: with the roughness '
          f'{figures["rough"]}, without {figures["exact"]}')
    assert figures['rough'][0] < figures['exact'][0]
    assert figures['rough'][1] < figures['exact'][1]
    assert figures['rough'][2] < figures['exact'][2]


def test_contacts_the_gaussian_puts_out_of_the_water_are_held_dry():
    """A lift-off contact whose immersion the filter's Gaussian puts above zero with less
    than contact_gate probability is dry at every sigma point (NonlinearForces held_dry).
    sealab_three_wing's keels sit 0.3 m clear at 5 kn and are never wet in the plant; without
    the gate Merwe's points at 7.7 sigma wetted them at most steps, and their 8 kN s/m damping
    on a sea rate drawn as far out pushed the hull: the hull's rates and the skids' were the
    worse for it. Off by default (CONTACT_GATE, docs/estimator.md item 19)."""
    from sealab_ros.core import state_ukf
    from sealab_ros.core.integrators import Integrator
    run = seeded_run('sealab_three_wing', 15.0, seed=1)
    model, result = run.model, run.result
    keels = np.array(['keel' in name for name in model.contact_names])
    assert keels.sum() == 3 and np.all(model.con_lift_off)
    # The core's forces: a keel held dry pushes as a keel out of the water, the others as
    # they are.
    nl = Integrator(model, 0.001, 'exact').nonlinear
    q = np.zeros((1, model.n))
    q[0, model.dof_index('hull.heave')] = -0.5          # keels and skids in the water
    v, u = np.zeros_like(q), np.zeros((1, model.n_inputs))
    Q_free, state = nl(q, v, u, u, want_state=True)
    assert state.contact_wet[0].all()
    Q_held, held_state = nl(q, v, u, u, want_state=True, held_dry=keels)
    np.testing.assert_array_equal(held_state.contact_wet[0], ~keels)
    np.testing.assert_array_equal(held_state.contact_force[0, keels], 0.0)
    np.testing.assert_array_equal(held_state.contact_force[0, ~keels],
                                  state.contact_force[0, ~keels])
    keel_force = state.contact_force[0, keels] @ model.con_G[keels]
    np.testing.assert_allclose(Q_free[0] - Q_held[0], keel_force, rtol=1e-12, atol=1e-9)
    assert state_ukf.CONTACT_GATE == 0.0
    figures = {}
    for gate in (1e-4, None):
        options = {} if gate is None else {'contact_gate': gate}
        filt, sensors, _, _ = trial_filter(run, 'ukf', **options)
        held = []
        step = filt.step

        def counted(t, imu=None, strokes=None, filt=filt, step=step, held=held):
            x = step(t, imu, strokes)
            held.append(np.zeros(len(keels), bool) if filt.held_dry is None
                        else filt.held_dry.copy())
            return x
        filt.step = counted
        out = sf.run_filter_offline(filt, result, sensors)
        held = np.array(held)[result.t >= 8.0]
        errors = [out.rms_error(model.n + model.dof_index(d), 8.0)
                  for d in ('hull.heave', 'hull.pitch', 'skid_front.heave', 'skid_rear.heave')]
        figures[gate] = (held.mean(axis=0), errors)
    held, gated = figures[1e-4]
    _, free = figures[None]
    print(f'\nsealab 5 kn, 15 s, after 8 s: share of steps held dry {np.round(held, 3)}; '
          f'rate errors hull heave, pitch, skids {np.round(gated, 4)} against '
          f'{np.round(free, 4)} without the gate')
    assert np.all(held[keels] == 1.0) and np.all(held[~keels] == 0.0)
    assert not figures[None][0].any()
    assert all(g < f for g, f in zip(gated, free)), (gated, free)
    for bad in (-0.1, 1.5, float('nan')):
        with pytest.raises(InputError, match='contact_gate'):
            trial_filter(run, 'ukf', contact_gate=bad)


def test_the_estimator_filter_is_chosen_by_the_vessel_or_pinned_by_the_scenario():
    """estimator_settings: filter 'auto' unless the scenario's estimator section pins one (a
    name it does not know stops the run); choose_filter ('auto') takes the UKF for a craft
    that jumps."""
    from sealab_ros.core import state_ukf
    from sealab_ros.core.scenario import ESTIMATOR_FILTERS, estimator_settings
    for name, expected in (('sealab_cruise', 'ukf'), ('default', 'kf')):
        sc = load_scenario(name)
        model = sc.model()
        assert estimator_settings(sc, model)['filter'] == 'auto'
        _, u, ud, _ = design_sea_record(sc, model)
        chosen, fraction = state_ukf.choose_filter(model, u, ud, sc.internal_dt)
        assert chosen == expected
        assert (fraction > state_ukf.LIFT_OFF_FRACTION) == (expected == 'ukf')
    for kind in ESTIMATOR_FILTERS:
        pinned = dataclasses.replace(sc, estimator={'filter': kind})
        assert estimator_settings(pinned, model)['filter'] == kind
    with pytest.raises(InputError, match='estimator.filter'):
        estimator_settings(dataclasses.replace(sc, estimator={'filter': 'kalman'}), model)


def test_the_ukf_restarts_mid_run_on_the_stationary_prior():
    """The node's mid-run restart (HeaveEstimator after a fault or a long gap) calls
    restart(): the UKF takes the stationary prior there, as the linear filter does, and goes
    on fusing; its own prior stays the one it was built with."""
    model, result, filt, sensors, _, _ = scenario_filter('sealab_three_wing', 2.0, 'ukf')
    readings, strokes = sensors.read_record(result)

    def run(steps):
        for k in steps:
            filt.step(result.t[k], {m: (readings[m][0][k], readings[m][1][k])
                                    for m in filt.mounts}, strokes[k])
    rest = filt.kf.P.copy()
    run(range(100))
    filt.restart()
    assert filt.initial == 'rest'
    assert filt.t is None and filt.steps == 0
    sea = filt.slice_u
    assert np.all(np.diag(filt.kf.P)[sea] > 10.0 * np.diag(rest)[sea])   # the sea running
    run(range(100, 300))
    assert np.all(np.isfinite(filt.state_vector)) and filt.fault() is None
    filt.reset()
    np.testing.assert_allclose(filt.kf.P, rest)
    with pytest.raises(InputError, match='initial'):
        filt.reset(initial='anywhere')


def test_the_ukf_told_of_the_sea_ramp_does_not_expect_crests_that_are_not_there():
    """sealab_cruise as shipped (10 kn), seed 3: the plant's sea ramps in over 5 s. A UKF that
    takes the full sea's noise from the first step expects lift from crests that are not
    there yet and rises off the truth, an offset that outlasts the ramp; told of the ramp
    (sea_ramp_time, as the estimator node is) it does not."""
    from sealab_ros.core import state_ukf
    run = seeded_run('sealab_cruise', 15.0, seed=3)
    sc, model, result, dt, mounts, design_u, design_ud = run
    assert sc.ramp_time == 5.0
    errors = {}
    for ramp in (0.0, sc.ramp_time):
        filt, sensors, _, _ = trial_filter(run, 'ukf', told_of_ramp=bool(ramp))
        assert filt.sea_ramp_time == ramp
        out = sf.run_filter_offline(filt, result, sensors)
        error = result.q[:, 0] - out.x[:, 0]
        errors[ramp] = (float(np.sqrt(np.mean(error[result.t < 5.0] ** 2))),
                        float(np.sqrt(np.mean(error[result.t >= 8.0] ** 2))))
    print(f'\nsealab_cruise 10 kn: hull heave rms error in the ramp / after 8 s: not told '
          f'{np.round(np.array(errors[0.0]) * 1e3, 1)} mm, told '
          f'{np.round(np.array(errors[sc.ramp_time]) * 1e3, 1)} mm')
    assert errors[sc.ramp_time][0] < 0.25 * errors[0.0][0]
    assert errors[sc.ramp_time][1] < 0.5 * errors[0.0][1]
    with pytest.raises(InputError, match='sea_ramp_time'):
        state_ukf.make_state_filter(model, dt, design_u, design_ud, sc.internal_dt, kind='ukf',
                                    mounts=mounts, imu=sc.imu_preset, sea_ramp_time=-1.0)


def test_the_contact_transform_tracks_as_the_unscented_one():
    """transform='contact' (core/contact_transform.py, docs/estimator.md item 12): the same UKF
    with quadrature in the contacts' subspace. sealab at 5 kn, seed 1, 20 s, after 10 s. It was
    the more consistent (NEES 0.6 of the unscented one's) while the unscented update reused
    the propagated sigma points, which carry no process noise; drawn from the prior with it,
    the unscented one is (docs/estimator.md item 17). Both track; the contact transform's
    NEES stays within 1.6 times the unscented one's."""
    figures = {}
    for transform in ('unscented', 'contact'):
        model, result, filt, sensors, _, _ = scenario_filter('sealab_three_wing', 20.0, 'ukf',
                                                             seed=1, transform=transform)
        assert filt.transform == transform
        out = sf.run_filter_offline(filt, result, sensors)
        sel = result.t >= SETTLE
        heave = model.dof_index(model.spec.cabin + '.heave')
        figures[transform] = (float(out.nees[sel].mean()), float(out.nis[sel].mean()),
                              out.rms_error(heave, SETTLE))
    print(f'\nsealab 5 kn, seed 1, 20 s: NEES / NIS / heave error: unscented '
          f'{figures["unscented"]}, contact {figures["contact"]}')
    assert figures['unscented'][0] < figures['contact'][0] < 1.6 * figures['unscented'][0]
    assert figures['contact'][2] < 1.2 * figures['unscented'][2]
    with pytest.raises(InputError, match='transform'):
        scenario_filter('sealab_three_wing', 1.0, 'ukf', transform='cubature')


def test_the_contact_transform_holds_in_the_closed_loop_with_a_switching_damper():
    # It diverged (heave-rate error 0.27 m/s over 12 s, 10 m/s over 20 s) while the filter's
    # IMU model took the sample at each switch with the new damping: see
    # test_the_imu_sample_at_a_damper_switch_is_read_with_the_damping_before_it.
    from sealab_ros.core import closed_loop as cl
    sc = load_scenario('sealab_cruise')
    sc = dataclasses.replace(sc, duration=12.0, sea={**sc.sea, 'wind_speed_kn': 5.0})
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    f, _ = cl.run_law(model, {'law': 'skyhook_on_off'}, 'estimate', t, u, ud, sc.control_every,
                      sc.internal_dt, since=sc.ramp_time + 2.0, scenario=sc, seed=sc.seed,
                      filter_args={'transform': 'contact'})
    print(f'\ncontact transform, skyhook on-off from the estimate: heave-rate error '
          f'{f.heave_rate_error * 1e3:.1f} mm/s')
    assert f.heave_rate_error < 0.02


class RandomOnOff:
    """A stand-in damper law that sets each damper to c_min or c_max at random every period:
    the roughest damping a semi-active damper can give the filter's model."""

    def __init__(self, model, seed):
        self.c_min, self.c_max = model.sus_c_min, model.sus_c_max
        self.rng = np.random.default_rng(seed)

    def command(self, state):
        return np.where(self.rng.random(len(self.c_min)) < 0.5, self.c_min, self.c_max)


def under_random_switching(scenario, duration, seed=5, since=2.0, semi_active=True, **sea):
    """(median NIS after ``since``, dim_z, cabin heave-rate rms error) of the state filter the
    closed loop builds from the estimate, told the applied damping, while RandomOnOff drives
    the plant's dampers (through their 15 Hz lag)."""
    from sealab_ros.core import closed_loop as cl
    sc = load_scenario(scenario)
    sc = dataclasses.replace(sc, duration=duration, **({'sea': {**sc.sea, **sea}} if sea else {}))
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    law = {'law': 'skyhook_on_off'} if semi_active else {'law': 'passive',
                                                         'c': model.sus_c.tolist()}
    controller = cl.Controller(model, law, 'estimate', t, u, ud, sc.control_every,
                               sc.internal_dt, scenario=sc, seed=sc.seed)
    controller.law = RandomOnOff(model, seed)
    nis = []

    def control(time_s, x, state):
        c = controller(time_s, x, state)
        nis.append((time_s, controller.filter.last_nis))
        return c

    result = simulate(model, t, u, ud, controller=control, control_every=sc.control_every,
                      output_every=10)
    nis = np.array(nis)
    figures = cl.figures(result, since, controller.estimates)
    return (float(np.median(nis[nis[:, 0] >= since, 1])), controller.filter.dim_z,
            figures.heave_rate_error)


@pytest.mark.slow
def test_the_imu_sample_at_a_damper_switch_is_read_with_the_damping_before_it():
    # The plant's reading at a stamp is the left limit (SensorEmulator, the vessel_plant
    # node): the damping of the period that ends there. The filters advanced their IMUs'
    # anti-alias states by that sample computed with the damping of the period that starts
    # there, which a switch of a skid's damper from 1 to 20 kN s/m turns into a 20 m/s^2
    # false step. Random switching, sealab 5 kn (UKF, unscented): median NIS 9-13 per second
    # before, 4-5 now; with the contact transform it diverged within 7 s of skyhook on-off.
    nis, dim_z, rate_error = under_random_switching('sealab_cruise', 8.0, wind_speed_kn=5.0)
    print(f'\nsealab UKF, random on-off damping: median NIS {nis:.2f} of {dim_z}, heave-rate '
          f'error {rate_error * 1e3:.1f} mm/s')
    assert nis < dim_z
    assert rate_error < 0.01


def test_the_linear_filter_takes_the_imu_filters_as_states_under_a_semi_active_law():
    # Its default moment expansion of the IMUs' anti-alias filters takes the acceleration as
    # smooth, which a switching damper steps: the rescue catamaran's NIS went to the hundreds.
    # Under a semi-active law the closed loop (and the state_estimator node, semi_active)
    # takes them as states (make_state_filter(semi_active=True)).
    nis, dim_z, rate_error = under_random_switching('default', 6.0)
    expansion, _, expansion_error = under_random_switching('default', 6.0, semi_active=False)
    print(f'\nrescue, random on-off damping: median NIS {nis:.2f} of {dim_z} (moment '
          f'expansion {expansion:.1f}), heave-rate error {rate_error * 1e3:.1f} mm/s '
          f'({expansion_error * 1e3:.1f})')
    assert nis < dim_z
    assert expansion > 3 * dim_z
    assert rate_error < expansion_error


def test_independent_samples_follow_the_autocorrelation_time():
    """sf.independent_samples is N / tau with Geyer's initial positive sequence: on the
    squares of an AR(1) series (a NEES-like series, tau = (1 + phi^2) / (1 - phi^2)) it gives
    N / tau back on average over series 200 tau long; a constant series is one sample (it
    drew its value once), and a series too short or not finite is refused."""
    rng = np.random.default_rng(11)
    n, reps = 20000, 60
    for phi in (0.0, 0.9, 0.99):
        tau = (1.0 + phi ** 2) / (1.0 - phi ** 2)
        e = rng.standard_normal((reps, n))
        x = np.empty_like(e)
        x[:, 0] = e[:, 0]
        for k in range(1, n):
            x[:, k] = phi * x[:, k - 1] + math.sqrt(1.0 - phi ** 2) * e[:, k]
        counts = np.array([sf.independent_samples(r ** 2) for r in x])
        ratio = float(np.mean(counts)) / (n / tau)
        print(f'\nphi {phi}: N / tau {n / tau:.0f}, estimated {np.mean(counts):.0f} '
              f'({ratio:.2f})')
        assert 0.8 < ratio < 1.25, phi
    assert sf.independent_samples(np.full(500, 3.0)) == 1
    for bad in ([1.0], [1.0, math.nan, 2.0], np.ones((3, 3))):
        with pytest.raises(InputError, match='series'):
            sf.independent_samples(bad)
