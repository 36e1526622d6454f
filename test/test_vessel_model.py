"""Vessel files, model assembly and integrators against analytic oracles."""
import copy
import os

import numpy as np
import pytest
import scipy.integrate
import yaml

from sealab_ros.core.errors import InputError
from sealab_ros.core.integrators import Integrator
from sealab_ros.core.linear_analysis import frequency_response, modes, regular_wave_rao
from sealab_ros.core.model import VesselModel, build_model
from sealab_ros.core.simulate import simulate
from sealab_ros.core.vessel_file import load_vessel, parse_vessel, shipped_vessels, vessel_path

SHIPPED = ['rescue_catamaran', 'rescue_catamaran:rigid', 'rescue_catamaran:optimum_damping',
           'rescue_catamaran:driven_pontoons', 'fridsma_cabin', 'fridsma_cabin:bare_hull',
           'fridsma_cabin:rigid_cabin', 'sealab_three_wing', 'sealab_three_wing:rigid_skids']


def raw_vessel(name):
    with open(vessel_path(name)) as handle:
        return yaml.safe_load(handle)


def fitted_amplitude(t, y, w):
    """Amplitude of the w component by least squares (no bias from partial periods)."""
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    coef = np.linalg.lstsq(basis, y, rcond=None)[0]
    return float(np.hypot(coef[0], coef[1]))


def base_excited_oscillator(mass=10.0, k=4000.0, c=60.0):
    """One mass on a spring-damper over a driven base: the transmissibility textbook case."""
    return {
        'name': 'sdof',
        'bodies': {'base': {'mass': 1.0, 'dofs': ['heave'], 'driven': True},
                   'mass': {'mass': mass, 'dofs': ['heave']}},
        'points': {'top': {'body': 'mass', 'at': [0, 0, 0]},
                   'base_top': {'body': 'base', 'at': [0, 0, 0]}},
        'elements': [{'type': 'suspension', 'name': 'spring', 'upper': 'top',
                      'lower': 'base_top', 'stiffness': k, 'damping': c}],
    }


def test_shipped_vessels_build():
    assert {'rescue_catamaran', 'fridsma_cabin', 'sealab_three_wing'} <= set(shipped_vessels())
    for name in SHIPPED:
        model = build_model(name)
        assert model.n >= 2
        assert np.all(np.linalg.eigvals(model.state_matrices()[0]).real < 0), name


def test_paper_parameters_are_in_the_files():
    rescue = build_model('rescue_catamaran')
    assert rescue.sus_k.tolist() == [4500.0, 4500.0]
    assert rescue.sus_c.tolist() == [294.0, 294.0]
    assert build_model('rescue_catamaran:optimum_damping').sus_c.tolist() == [221.0, 221.0]
    spec = load_vessel('rescue_catamaran')
    assert spec.body('platform').mass == 43.0 and spec.body('platform').roll_inertia == 22.25
    assert spec.body('pontoon_left').mass == 53.5
    assert spec.body('pontoon_left').cg[1] - spec.body('pontoon_right').cg[1] == 1.63
    fridsma = build_model('fridsma_cabin')
    assert fridsma.sus_k.tolist() == [115.0, 115.0] and fridsma.sus_c.tolist() == [9.0, 9.0]
    assert fridsma.reference_speed == pytest.approx(1.2 * np.sqrt(9.80665 * 1.5), rel=1e-3)


def test_fridsma_static_deflection_is_reported():
    # 16.4 kg on two 115 N/m springs: 0.70 m, the number the fidelity issue asks to state.
    model = build_model('fridsma_cabin')
    for deflection in model.static_deflection.values():
        assert deflection == pytest.approx(16.4 * 9.80665 / (2 * 115.0), rel=1e-6)


def test_single_dof_transmissibility_matches_closed_form():
    m, k, c = 10.0, 4000.0, 60.0
    model = VesselModel(parse_vessel(base_excited_oscillator(m, k, c)))
    omega = np.linspace(2.0, 60.0, 30)
    H = frequency_response(model, omega)[:, 0, 0]
    exact = np.sqrt((k ** 2 + (c * omega) ** 2) / ((k - m * omega ** 2) ** 2 + (c * omega) ** 2))
    np.testing.assert_allclose(np.abs(H), exact, rtol=1e-10)
    from sealab_ros.core.linear_analysis import transmissibility
    np.testing.assert_allclose(transmissibility(model, omega, 0, 'mass', [0, 0, 0]), exact,
                               rtol=1e-10)
    # A point on the driven base moves with the base itself (it read 0).
    np.testing.assert_allclose(transmissibility(model, omega, 0, 'base', [0, 0, 0]), 1.0)
    # And in the time domain: steady-state amplitude of a simulated harmonic base motion.
    w = np.sqrt(k / m)
    dt = 1e-3
    t = np.arange(0.0, 20.0, dt)
    u = (0.01 * np.sin(w * t))[:, None]
    ud = (0.01 * w * np.cos(w * t))[:, None]
    result = simulate(model, t, u, ud)
    steady = t > 15.0
    amplitude = fitted_amplitude(t[steady], result.q[steady, 0], w)
    expected = 0.01 * np.sqrt((k ** 2 + (c * w) ** 2) / (c * w) ** 2)
    assert amplitude == pytest.approx(expected, rel=1e-4)


def test_cabin_heave_and_pitch_frequencies_match_closed_form():
    # Cabin on the two Table 6 springs over a hull held still: w_heave = sqrt(2K/M),
    # w_pitch = sqrt(2 K l^2 / I), undamped.
    raw = raw_vessel('fridsma_cabin')
    raw['bodies']['hull']['driven'] = True
    for element in raw['elements']:
        if element['type'] == 'suspension':
            element['damping'] = element['damping_min'] = 0.0
    model = VesselModel(parse_vessel(raw, source='fridsma hull fixed'))
    freqs = sorted(mode.natural_frequency_hz * 2 * np.pi for mode in modes(model))
    heave = np.sqrt(2 * 115.0 / 16.4)
    pitch = np.sqrt(2 * 115.0 * 0.36 ** 2 / 2.07)
    np.testing.assert_allclose(freqs, sorted([heave, pitch]), rtol=1e-9)
    shapes = {mode.dominant_dof for mode in modes(model)}
    assert shapes == {'cabin.heave', 'cabin.pitch'}


def welded_cabin_boat(height, hull_mass=10.0, cabin_mass=5.0, hull_inertia=1.0):
    """A hull on two ground springs carrying a point-mass cabin welded ``height`` above its cg.

    Symmetric about the cg, so heave and pitch are uncoupled: the pitch mode is
    sqrt(2 k l^2 / I) with I the pitch inertia about the combined cg.
    """
    return {
        'name': 'welded_cabin',
        'bodies': {'hull': {'mass': hull_mass, 'inertia': {'pitch': hull_inertia},
                            'dofs': ['heave', 'pitch']},
                   'cabin': {'mass': cabin_mass, 'cg': [0.0, 0.0, height], 'dofs': ['heave']}},
        'points': {'bow': {'body': 'hull', 'at': [0.3, 0.0, 0.0]},
                   'stern': {'body': 'hull', 'at': [-0.3, 0.0, 0.0]}},
        'elements': [{'type': 'suspension', 'name': name, 'upper': name, 'lower': 'ground',
                      'stiffness': 1000.0, 'damping': 0.0} for name in ('bow', 'stern')],
        'rigid_joins': [{'body': 'cabin', 'to': 'hull'}],
    }


def test_welded_cabin_pitches_about_the_combined_cg():
    # Surge free and condensed out: pitch inertia I_h + I_c + m_h m_c / (m_h + m_c) h^2
    # (the parallel-axis term about the combined cg), the point-mass cabin having I_c = 0.
    m_h, m_c, I_h, h = 10.0, 5.0, 1.0, 0.5
    model = VesselModel(parse_vessel(welded_cabin_boat(h, m_h, m_c, I_h), source='welded'))
    pitch = model.dof_labels.index('hull.pitch')
    heave = model.dof_labels.index('hull.heave')
    inertia = I_h + m_h * m_c / (m_h + m_c) * h ** 2
    assert model.M[pitch, pitch] == pytest.approx(inertia, rel=1e-12)
    assert model.M[heave, heave] == m_h + m_c and model.M[heave, pitch] == 0.0
    lowest = modes(model)[0]
    assert lowest.dominant_dof == 'hull.pitch'
    assert lowest.natural_frequency_hz * 2 * np.pi == pytest.approx(
        np.sqrt(2 * 1000.0 * 0.3 ** 2 / inertia), rel=1e-9)


def test_body_welded_at_the_carrier_cg_changes_nothing():
    welded = VesselModel(parse_vessel(welded_cabin_boat(0.0), source='welded at the cg'))
    merged = welded_cabin_boat(0.0, hull_mass=15.0)
    del merged['bodies']['cabin'], merged['rigid_joins']
    alone = VesselModel(parse_vessel(merged, source='one body of the same mass'))
    np.testing.assert_array_equal(welded.M, alone.M)
    np.testing.assert_array_equal(welded.M, np.diag([15.0, 1.0]))


def test_rigid_catamaran_rolls_about_the_combined_cg():
    # Pontoons welded 0.55 m below the platform cg: sway condensed out the same way as surge;
    # their 57 kg heave added mass acts at their own cg, 0.815 m out.
    model = build_model('rescue_catamaran:rigid')
    roll = model.dof_labels.index('platform.roll')
    pontoons, platform = 2 * 53.5, 43.0
    combined_cg_term = platform * pontoons / (platform + pontoons) * 0.55 ** 2
    inertia = 22.25 + (pontoons + 2 * 57.0) * 0.815 ** 2 + combined_cg_term
    assert model.M[roll, roll] == pytest.approx(inertia, rel=1e-12)


def undamped(name):
    raw = raw_vessel(name)
    for element in raw['elements']:
        for key in ('damping', 'damping_min', 'damping_per_speed'):
            if key in element:
                element[key] = 0.0
        element.pop('stroke_limits', None)
        element.pop('end_stop', None)
        if element['type'] == 'water_contact':
            element['lift_off'] = False
    return VesselModel(parse_vessel(raw, source=f'{name} undamped'))


@pytest.mark.parametrize('name', ['rescue_catamaran', 'fridsma_cabin'])
def test_energy_conserved_with_damping_off(name):
    model = undamped(name)
    assert np.allclose(model.C, 0.0)
    dt = 1e-3
    t = np.arange(0.0, 60.0, dt)
    x0 = np.zeros(2 * model.n)
    x0[:model.n] = 0.02
    zeros = np.zeros((len(t), model.n_inputs))
    result = simulate(model, t, zeros, zeros, x0=x0)
    M, K = model.M, model.K
    energy = 0.5 * np.einsum('ij,jk,ik->i', result.v, M, result.v) + \
        0.5 * np.einsum('ij,jk,ik->i', result.q, K, result.q)
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-6


def harmonic_inputs(model, amplitude, freq_hz, duration, dt, heading=3 * np.pi / 4):
    t = np.arange(0.0, duration + dt / 2, dt)
    w = 2 * np.pi * freq_hz
    k = w ** 2 / 9.80665
    ramp = np.clip(t / 2.0, 0.0, 1.0)
    u = np.zeros((len(t), model.n_inputs))
    ud = np.zeros_like(u)
    for j, (x, y) in enumerate(model.probe_xy):
        phase = k * (x * np.cos(heading) + y * np.sin(heading))
        u[:, j] = amplitude * ramp * np.sin(w * t - phase)
        ud[:, j] = amplitude * (ramp * w * np.cos(w * t - phase)
                                + (t < 2.0) / 2.0 * np.sin(w * t - phase))
    return t, u, ud


def test_exact_and_fixed_step_agree_on_linear_case():
    model = build_model('rescue_catamaran')
    t, u, ud = harmonic_inputs(model, 0.03, 0.8, 10.0, 1e-3)
    exact = simulate(model, t, u, ud)
    assert exact.solver == 'modal'
    # A damping command equal to nominal forces the stepwise path of both schemes.
    nominal = model.sus_c * (1 + 1e-12)
    stepwise = simulate(model, t, u, ud, damping=nominal)
    rk4 = simulate(model, t, u, ud, damping=nominal, method='rk4')
    scale = np.abs(exact.q).max()
    assert np.abs(stepwise.q - exact.q).max() < 1e-8 * scale
    assert np.abs(rk4.q - exact.q).max() < 1e-6 * scale


def test_nonlinear_step_error_against_reference_solution():
    # 0.4 m impacts lift the pontoons out of the water: lift-off is active.
    model = build_model('rescue_catamaran')
    t, u, ud = harmonic_inputs(model, 0.4, 0.8, 6.0, 1e-3, heading=np.pi)
    result = simulate(model, t, u, ud)
    assert result.solver == 'stepwise-exact'
    assert (~result.contact_wet).any()
    integrator = Integrator(model, 1e-3)
    A, B = integrator.A, integrator.B
    Qlin = integrator.linear_forces(u, ud)
    nl = integrator.nonlinear
    n = model.n

    def rhs(time, x):
        ui = np.array([np.interp(time, t, u[:, i]) for i in range(model.n_inputs)])
        udi = np.array([np.interp(time, t, ud[:, i]) for i in range(model.n_inputs)])
        Qi = np.array([np.interp(time, t, Qlin[:, i]) for i in range(n)])
        return A @ x + B @ (Qi + nl(x[:n], x[n:], ui, udi))

    sel = slice(0, 3001)
    reference = scipy.integrate.solve_ivp(rhs, (0.0, t[3000]), np.zeros(2 * n), method='LSODA',
                                          t_eval=t[sel], rtol=1e-9, atol=1e-11, max_step=1e-3)
    error = np.abs(reference.y[:n].T - result.q[sel]).max()
    assert error < 2e-3 * np.abs(result.q[sel]).max()


def test_rao_is_consistent_with_time_domain():
    model = build_model('fridsma_cabin')
    wave_omega = np.sqrt(9.80665 * 2 * np.pi / 4.5)    # lambda/L = 3
    rao, omega_e = regular_wave_rao(model, [wave_omega])
    dt = 1e-3
    t = np.arange(0.0, 30.0, dt)
    k = wave_omega ** 2 / 9.80665
    a = 0.001   # small so no contact lifts off
    x = model.probe_xy[:, 0]
    phase = -k * x * np.cos(np.pi)
    u = a * np.cos(omega_e[0] * t[:, None] + phase[None, :])
    # The strips' rate input is the surface's own vertical velocity (earth_fixed probes).
    rate = np.where(model.probe_earth_fixed, wave_omega, omega_e[0])
    assert model.probe_earth_fixed.all()
    ud = -a * rate[None, :] * np.sin(omega_e[0] * t[:, None] + phase[None, :])
    result = simulate(model, t, u, ud)
    steady = t > 20.0
    heave = result.dof('cabin.heave')[steady]
    measured = fitted_amplitude(t[steady], heave, omega_e[0]) / a
    assert measured == pytest.approx(abs(rao[0, model.dof_index('cabin.heave')]), rel=1e-3)


# ----------------------------------------------------------------------------- bad input
def write(tmp_path, raw):
    path = os.path.join(tmp_path, 'vessel.yaml')
    with open(path, 'w') as handle:
        yaml.safe_dump(raw, handle)
    return path


def refused(tmp_path, raw, *fragments):
    path = write(tmp_path, raw)
    with pytest.raises(InputError) as info:
        build_model(path)
    message = str(info.value)
    assert path in message
    for fragment in fragments:
        assert fragment in message, message
    return message


def test_missing_field_refused(tmp_path):
    raw = raw_vessel('rescue_catamaran')
    del raw['bodies']['platform']['mass']
    refused(tmp_path, raw, 'bodies.platform.mass', 'missing')


def test_negative_mass_refused(tmp_path):
    raw = raw_vessel('rescue_catamaran')
    raw['bodies']['platform']['mass'] = -43.0
    refused(tmp_path, raw, 'bodies.platform.mass', '-43.0', '> 0')


def test_non_positive_definite_mass_refused(tmp_path):
    raw = raw_vessel('fridsma_cabin')
    for element in raw['elements']:
        if element['type'] == 'hydrodynamics':
            element['added_mass'] = [[1.0, 50.0], [50.0, 1.0]]
    refused(tmp_path, raw, 'hull_added_mass.added_mass', 'positive semi-definite')


def test_unknown_element_type_refused(tmp_path):
    raw = raw_vessel('rescue_catamaran')
    raw['elements'][0]['type'] = 'magic_spring'
    refused(tmp_path, raw, 'elements[0].type', 'magic_spring', 'suspension')


def test_other_bad_fields_refused(tmp_path):
    raw = raw_vessel('rescue_catamaran')
    raw['elements'][0]['upper'] = 'nowhere'
    refused(tmp_path, raw, 'upper', 'nowhere')
    raw = raw_vessel('rescue_catamaran')
    raw['bodies']['platform']['dofs'] = ['heave', 'yaw']
    refused(tmp_path, raw, 'dofs', 'yaw')
    raw = raw_vessel('rescue_catamaran')
    raw['elements'][0]['damping'] = 5000.0
    refused(tmp_path, raw, 'damping', 'damping_min')
    with pytest.raises(InputError, match='variant'):
        build_model('rescue_catamaran:no_such_variant')
    with pytest.raises(InputError, match='no such vessel file'):
        build_model('no_such_vessel')


def test_damper_bandwidth_is_a_suspension_field(tmp_path):
    """Each damper's first-order lag: the file's value, or the default; zero or negative is
    refused with the field named."""
    from sealab_ros.core.vessel_file import DEFAULT_DAMPER_BANDWIDTH_HZ
    model = build_model('rescue_catamaran')
    np.testing.assert_array_equal(model.sus_bandwidth_hz, DEFAULT_DAMPER_BANDWIDTH_HZ)
    raw = raw_vessel('rescue_catamaran')
    raw['elements'][0]['damper_bandwidth_hz'] = 5.0
    np.testing.assert_array_equal(build_model(write(tmp_path, raw)).sus_bandwidth_hz,
                                  [5.0, DEFAULT_DAMPER_BANDWIDTH_HZ])
    for bad in (0.0, -3.0, 'fast'):
        raw['elements'][0]['damper_bandwidth_hz'] = bad
        refused(tmp_path, raw, 'elements.suspension_left.damper_bandwidth_hz', str(bad))


def test_unsupported_body_refused(tmp_path):
    raw = copy.deepcopy(base_excited_oscillator())
    raw['elements'] = []
    refused(tmp_path, raw, 'restoring', 'mass.heave')


def test_static_equilibrium_is_consistent_with_its_wet_contacts_or_refused():
    """Hydrofoil moved ahead (the SEALAB divergence scan): the active-set iteration used to
    stop on a cycle with a skid 1.4 mm under water counted dry. Every answer is now either
    consistent (wet contacts immersed, dry ones clear) or a refusal: past the boundary the
    trim lift leaves no equilibrium (the energy has no minimum)."""
    import dataclasses
    from sealab_ros.core.vessel_file import load_vessel
    spec = load_vessel('sealab_three_wing')
    point = spec.points['hydrofoil_ac']
    outcomes = []
    for x in (-0.30, 0.0, 0.15, 0.30, 0.35):
        foil = dataclasses.replace(point, at=(x,) + tuple(point.at[1:]))
        moved = dataclasses.replace(spec, points={**spec.points, 'hydrofoil_ac': foil})
        try:
            model = VesselModel(moved, speed=25.0)
        except InputError as error:
            assert 'no equilibrium' in str(error) or 'restoring' in str(error)
            outcomes.append('refused')
            continue
        lift, wet, imm = model.con_lift_off, model.con_active, model.con_immersion
        assert not np.any(lift & wet & (imm <= 0.0)) and not np.any(lift & ~wet & (imm > 0.0))
        outcomes.append('consistent')
    assert outcomes[0] == 'consistent' and outcomes[-1] == 'refused', outcomes


def test_added_mass_on_a_welded_body_acts_through_its_own_cg():
    """A hydrodynamics element on a body welded to a host at an arm dx acts on the body's own
    heave, w = z - dx theta: its matrices enter M and K through r = [1, -dx] (they landed on
    the host's heave alone). On rescue_catamaran:rigid the pontoons' 57 kg then adds
    2 x 57 x 0.815^2 to the roll inertia: roll at 1.288 Hz (it read 1.698 Hz)."""
    from sealab_ros.core.linear_analysis import modes
    raw = {
        'name': 'welded_float',
        'bodies': {'host': {'mass': 20.0, 'inertia': {'pitch': 2.0}, 'dofs': ['heave', 'pitch']},
                   'float': {'mass': 5.0, 'cg': [0.7, 0.0, 0.0], 'dofs': ['heave']}},
        'points': {'under': {'body': 'host', 'at': [0.0, 0.0, 0.0]}},
        'rigid_joins': [{'body': 'float', 'to': 'host'}],
        'elements': [{'type': 'hydrodynamics', 'name': 'water', 'body': 'float',
                      'added_mass': [[10.0]], 'restoring': [[500.0]]},
                     {'type': 'hydrodynamics', 'name': 'host_water', 'body': 'host',
                      'restoring': [[1000.0, 0.0], [0.0, 300.0]]}],
    }
    model = VesselModel(parse_vessel(raw, source='welded_float'))
    bare = dict(raw, elements=raw['elements'][1:])
    base = VesselModel(parse_vessel(bare, source='welded_float'))
    r = np.array([1.0, -0.7])
    np.testing.assert_allclose(model.M - base.M, 10.0 * np.outer(r, r), atol=1e-12)
    np.testing.assert_allclose(model.K - base.K, 500.0 * np.outer(r, r), atol=1e-9)
    rigid = build_model('rescue_catamaran:rigid')
    roll = [m for m in modes(rigid) if m.dominant_dof == 'platform.roll']
    assert roll[0].natural_frequency_hz == pytest.approx(1.288, abs=5e-4)


@pytest.mark.parametrize('name', ['rescue_catamaran:rigid', 'rescue_catamaran:arch_fixed',
                                  'rescue_catamaran:articulated', 'fridsma_cabin:rigid_cabin',
                                  'sealab_three_wing:rigid_skids', 'wamv16:rigid'])
def test_horizontal_motion_is_about_the_combined_cg(name):
    """The model condenses the craft's surge and sway out (no horizontal force): the free
    bodies' horizontal momentum is zero, so every point's horizontal rows carry the hidden X,
    and a welded craft rotates about its combined cg. The rows the IMUs and the lateral
    acceleration read were about the carrier's cg: rescue_catamaran:rigid's platform cg swayed
    0 where it sways -0.392 m per rad of roll (its rms lateral acceleration 0.055 g for 0.12 g)."""
    model = build_model(name)
    free = [b for b in model.spec.bodies if not model.spec.body(model.carrier[b.name]).driven]
    for axis in ('surge_q', 'sway_q'):
        momentum = sum(b.mass * getattr(model.point_kinematics(b.name, b.cg), axis)
                       for b in free)
        np.testing.assert_allclose(momentum, 0.0, atol=1e-9)
    if name == 'rescue_catamaran:rigid':
        platform = model.spec.body('platform')
        masses = np.array([b.mass for b in free])
        z_cg = masses @ np.array([b.cg[2] for b in free]) / masses.sum()
        roll = model.point_kinematics('platform', platform.cg).roll_q
        sway = model.point_kinematics('platform', platform.cg).sway_q
        np.testing.assert_allclose(sway, -(platform.cg[2] - z_cg) * roll, atol=1e-12)
        assert platform.cg[2] - z_cg == pytest.approx(0.392, abs=1e-3)


def test_a_craft_without_welded_bodies_keeps_its_horizontal_rows():
    for name in ('rescue_catamaran', 'fridsma_cabin', 'sealab_three_wing', 'wamv16'):
        model = build_model(name)
        for body in model.spec.bodies:
            kin = model.point_kinematics(body.name, body.cg)
            raw = model._carrier_kinematics(body.name, body.cg)
            np.testing.assert_array_equal(kin.surge_q, raw.surge_q)
            np.testing.assert_array_equal(kin.sway_q, raw.sway_q)


def test_a_run_that_diverges_at_too_long_a_step_is_refused_naming_the_step():
    """The explicit nonlinear forces limit the step: the three-wing craft held at c_max (its
    skids' (c - c_nominal) / m of 187 1/s) diverged to 1e288 at 0.02 s and was returned as a
    result; now an error names internal_dt. At 0.01 s it runs."""
    from sealab_ros.core.errors import InputError
    from sealab_ros.core.simulate import simulate
    model = build_model('sealab_three_wing')
    for dt, diverges in ((0.01, False), (0.02, True)):
        t = np.arange(0.0, 5.0 + dt / 2, dt)
        u = np.zeros((t.size, model.n_inputs))
        x0 = np.zeros(2 * model.n)
        x0[0] = 0.002
        run = lambda: simulate(model, t, u, u, damping=model.sus_c_max, x0=x0)  # noqa: E731
        if diverges:
            with pytest.raises(InputError, match=r'internal_dt = 0.02: is too long'):
                run()
        else:
            assert np.all(np.isfinite(run().q))


def test_step_size_warnings_name_the_element_and_the_step_that_fits():
    """integrators.step_size_warnings: the elements the exact scheme takes explicitly (end
    stops, lifting contacts, the damping commanded beyond nominal) against the step. The
    shipped scenarios are quiet at their own internal_dt; at 5 ms the end stops speak, each
    naming its omega dt and the step that fits, and at that step they are quiet again. The
    omega is the stop-engaged model's own highest mode (an independent eigen-solve)."""
    import re
    from sealab_ros.core.integrators import STIFF_OMEGA_DT_MAX, step_size_warnings
    from sealab_ros.core.scenario import load_scenario
    for name in ('default', 'fridsma_regular_head', 'rescue_impact_large_heave',
                 'rescue_measured_in', 'sealab_cruise', 'wamv16_survey'):
        sc = load_scenario(name)
        assert step_size_warnings(sc.model(), sc.internal_dt) == [], name
    model = load_scenario('default').model()
    found = step_size_warnings(model, 0.005)
    assert len(found) == 2 and all('end stop (100000 N/m)' in w for w in found)
    omega = float(re.search(r'omega ([\d.]+) rad/s', found[0]).group(1))
    fits = float(re.search(r'; ([\d.e-]+) s or shorter', found[0]).group(1))
    # Both stops engaged: the highest mode of M^-1 (K + k_stop G^T G) is the stop's.
    K = model.K + model.sus_G.T @ np.diag(model.sus_stop_k) @ model.sus_G
    highest = np.sqrt(np.max(np.linalg.eigvals(model.M_inv @ K).real))
    print(f'\nrescue end stop: omega {omega:.2f} rad/s, stop-engaged highest mode '
          f'{highest:.2f} rad/s; fits {fits:g} s')
    assert omega == pytest.approx(highest, rel=0.1)
    assert fits == pytest.approx(STIFF_OMEGA_DT_MAX / omega, rel=1e-2)
    assert not any('end stop' in w for w in step_size_warnings(model, 0.99 * fits))
    sealab = load_scenario('sealab_cruise').model()
    assert any('damping up to c_max' in w for w in step_size_warnings(sealab, 0.01))
