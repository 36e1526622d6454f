"""Paper 000 (SEALAB three-wing vehicle): the rows of sealab_ros.fidelity.sealab, each checked
against an independent computation or a property that a wrong result would break."""
import numpy as np
import pytest

from sealab_ros.core.errors import InputError
from sealab_ros.core import waves
from sealab_ros.core.model import build_model
from sealab_ros.core.simulate import simulate
from sealab_ros.core.vessel_file import load_vessel
from sealab_ros.fidelity import sealab

SPEC = load_vessel(sealab.VESSEL)


# Stiffer suspensions at 50 m/s have no static trim with the skids wet (the foils' lift would
# hold them above the water), so the varied set-ups stop at 25 m/s; below about 25 kN/m at
# 25 m/s the first hull strip is wet at trim too (the paper's model has the skids only).
@pytest.mark.parametrize('speed, stiffness, damping',
                         [(s, None, None) for s in sealab.EIGEN_SPEEDS]
                         + [(12.5, 120e3, 12e3), (25.0, 30e3, 3e3), (25.0, 120e3, 18e3)])
def test_paper_assembly_has_the_core_models_roots(speed, stiffness, damping):
    overrides = sealab.suspension_overrides(stiffness=stiffness, damping=damping)
    model = build_model(sealab.VESSEL, speed=speed, overrides=overrides)
    assert sealab.skids_only_wet(model)
    H, G, labels = sealab.paper_matrices(load_vessel(sealab.VESSEL, overrides=overrides),
                                         speed)
    assert H.shape == G.shape == (8, 8) and len(labels) == 8
    mismatch = sealab.root_mismatch(sealab.roots_from_g_inverse_h(H, G),
                                    sealab.model_roots(model))
    assert mismatch < 1e-9


def test_paper_assembly_is_sensitive_to_its_parameters():
    """The agreement above is not automatic: 10 % more suspension stiffness in the paper
    assembly alone moves the roots well beyond the tolerance."""
    model = build_model(sealab.VESSEL)
    stiffer = load_vessel(sealab.VESSEL, overrides=sealab.suspension_overrides(stiffness=55e3))
    H, G, _ = sealab.paper_matrices(stiffer, model.reference_speed)
    assert sealab.root_mismatch(sealab.roots_from_g_inverse_h(H, G),
                                sealab.model_roots(model)) > 1e-3


def test_g_inverse_h_spectrum_is_the_reciprocal_of_the_state_matrix_spectrum():
    H, G, _ = sealab.paper_matrices(SPEC, 25.0)
    mu = np.linalg.eigvals(np.linalg.solve(G, H))
    direct = np.linalg.eigvals(-np.linalg.solve(H, G))        # x' = -H^-1 G x
    assert sealab.root_mismatch(-1.0 / mu, direct) < 1e-9
    assert sealab.root_mismatch(sealab.roots_from_g_inverse_h(H, G), direct) < 1e-12
    # Stable roots <-> Re mu > 0.
    assert np.all(direct.real < 0) and np.all(mu.real > 0)


def test_equation_7_as_printed_is_singular_and_ignores_the_suspension():
    H, G, _ = sealab.paper_matrices(SPEC, 25.0, printed=True)
    assert np.linalg.matrix_rank(G) == 7
    assert np.linalg.matrix_rank(sealab.paper_matrices(SPEC, 25.0)[1]) == 8
    soft, stiff = (load_vessel(sealab.VESSEL, overrides=sealab.suspension_overrides(
        stiffness=k, damping=c)) for k, c in ((10e3, 1e3), (500e3, 20e3)))
    printed = [np.sort_complex(sealab.printed_roots(s, 25.0)) for s in (soft, stiff)]
    np.testing.assert_allclose(printed[0], printed[1], atol=1e-9)
    full = [sealab.roots_from_g_inverse_h(*sealab.paper_matrices(s, 25.0)[:2])
            for s in (soft, stiff)]
    assert sealab.root_mismatch(full[0], full[1]) > 0.1
    # The printed form's roots are the hull without the skids plus the skids on the water
    # alone: sqrt(k_w / m_s) for the skid pair.
    contact = next(e.params for e in SPEC.elements if e.name == 'water_skid_front')
    k_w = contact['stiffness'] + contact['stiffness_per_speed_squared'] * 25.0 ** 2
    mass = SPEC.body('skid_front').mass
    assert np.min(np.abs(np.abs(printed[0]) - np.sqrt(k_w / mass))) < 1e-6


def test_divergence_boundary_by_roots_and_by_det_g_agree_and_separate_stable_from_unstable():
    positions = []
    for speed in sealab.EIGEN_SPEEDS:
        by_roots = sealab.divergence_position(speed, spec=SPEC)
        by_det = sealab.divergence_position(speed, criterion=sealab.paper_stiffness_determinant,
                                            spec=SPEC)
        assert by_roots == pytest.approx(by_det, abs=1e-6)
        assert sealab.max_growth_rate(by_roots - 0.05, speed, SPEC) < 0.0
        assert sealab.max_growth_rate(by_roots + 0.05, speed, SPEC) > 0.0
        positions.append(by_roots)
    # The foils' lift slope grows as U^2 and the suspensions' stiffness does not: the stable
    # range of hydrofoil positions shrinks with speed, but holds the file's -0.3 m.
    assert positions[0] > positions[1] > positions[2] > -0.3


def test_root_loci_stay_stable_and_reject_unknown_parameters():
    roots = sealab.root_locus('damping', [1e3, 20e3])
    assert roots.shape == (2, 8) and np.all(roots.real < 0)
    with pytest.raises(InputError):
        sealab.root_locus('mass', [1.0])
    with pytest.raises(InputError):
        sealab.root_mismatch([1, 2], [1])


def test_linear_dry_fraction_has_the_variance_of_a_linear_time_domain_run():
    """sigma of the skids' relative motion from the RAO integral against the same linear
    model in the time domain (contacts glued, no stops, hull strips out of reach), 120 s of
    the scenario's sea at 25 m/s; the components are deterministic in amplitude, so the
    difference is the spectral discretisation only."""
    speed = 25.0
    glued = {f'elements.{c}.lift_off': False for c in sealab.SKID_CONTACTS}
    glued.update({f'elements.{n}.stroke_limits': None for n in sealab.SUSPENSIONS})
    glued.update({f'elements.water_keel_{p}.draft': -5.0 for p in ('bow', 'mid', 'stern')})
    model = build_model(sealab.VESSEL, speed=speed, overrides=glued)
    components, _ = sealab.sea_components(speed, 120.0)
    field = waves.synthesize(components, model.probe_xy[:, 0], model.probe_xy[:, 1], 120.0,
                             5e-3, speed=speed)
    result = simulate(model, field.t, field.elevation, field.elevation_rate)
    assert result.solver == 'modal'
    columns = [model.contact_names.index(c) for c in sealab.SKID_CONTACTS]
    relative = result.q @ model.con_G[columns].T + result.inputs @ model.con_H[columns].T
    settled = result.t > 20.0
    fractions, sigma, immersion = sealab.linear_dry_fraction(speed)
    np.testing.assert_allclose(relative[settled].std(axis=0), sigma, rtol=0.03)
    np.testing.assert_allclose((relative[settled] > immersion).mean(axis=0), fractions,
                               atol=0.03)
    assert sealab.linear_dry_fraction(5.0)[0].max() < sealab.CONTACT_LOSS_THRESHOLD
    # The linear estimate crosses the threshold in a jump: where the static trim lifts the
    # last hull strip out of the water, the hull loses that stiffness and the skids' relative
    # motion grows.
    critical = sealab.linear_critical_speed()
    below, above = (build_model(sealab.VESSEL, speed=critical + d) for d in (-0.01, 0.01))
    assert below.con_active.sum() == above.con_active.sum() + 1
    assert (sealab.linear_dry_fraction(critical - 0.01)[0].max() < sealab.CONTACT_LOSS_THRESHOLD
            < sealab.linear_dry_fraction(critical + 0.01)[0].max())


def test_sea_refuses_a_speed_beyond_its_encounter_grid():
    with pytest.raises(InputError):
        sealab.sea_components(500.0, 10.0)


@pytest.fixture(scope='module')
def sweep():
    return sealab.speed_sweep([5.0, 10.0, 20.0, 40.0], duration=20.0)


def test_contact_loss_grows_with_speed(sweep):
    losses = [s['loss'] for s in sweep]
    assert losses == sorted(losses)
    assert losses[0] < sealab.CONTACT_LOSS_THRESHOLD < losses[-1]
    assert losses[-1] - losses[0] > 0.3
    for s in sweep:
        assert s['loss'] == max(s['dry_fraction'])
        assert 0.0 <= s['both_dry'] <= min(s['dry_fraction'])


def test_critical_speed_is_reproducible_for_a_seed_and_separates_the_regimes(sweep):
    first = sealab.critical_speed(sweep[:2], duration=20.0, xtol=1.0)
    assert 5.0 < first < 10.0
    # brentq is deterministic, so the critical speed repeats exactly if the runs do: the
    # same speed and seed give bit-identical statistics, another seed does not.
    below = sealab.contact_statistics(*sealab.constant_speed_run(first - 1.0, 20.0))
    assert sealab.contact_statistics(*sealab.constant_speed_run(first - 1.0, 20.0)) == below
    other_seed = sealab.contact_statistics(*sealab.constant_speed_run(first - 1.0, 20.0, 11))
    assert other_seed != below
    above = sealab.contact_statistics(*sealab.constant_speed_run(first + 1.0, 20.0))
    assert (sealab.contact_loss_fraction(below) < sealab.CONTACT_LOSS_THRESHOLD
            < sealab.contact_loss_fraction(above))
    # No crossing in the sweep: no critical speed.
    assert sealab.critical_speed(sweep[:1], duration=20.0) is None


def test_pitch_peak_speed_is_the_parabola_vertex():
    sweep = [{'speed': u, 'pitch_rms': 5.0 - (u - 13.0) ** 2} for u in (8.0, 12.0, 16.0, 20.0)]
    speed, pitch = sealab.pitch_peak_speed(sweep)
    assert speed == pytest.approx(13.0) and pitch == pytest.approx(5.0)


def test_constant_speed_run_refuses_bad_speed():
    with pytest.raises(InputError):
        sealab.constant_speed_run(-1.0, 10.0)


def test_acceleration_run_follows_its_speed_programme():
    t = np.linspace(0.0, 20.0, 201)
    profile = sealab.acceleration_profile(t, 10.0, 50.0, 4.0, 2.0)
    assert profile[0] == 10.0 and profile[-1] == 50.0 and np.all(np.diff(profile) >= 0)
    assert profile[np.searchsorted(t, 7.0)] == pytest.approx(30.0)
    model, result, speed = sealab.acceleration_run(14.0, acceleration=4.0, hold_time=2.0,
                                                   wave_record=120.0)
    assert speed.max() == 50.0 and result.solver.startswith('stepwise')
    assert np.all(np.isfinite(result.q)) and np.all(np.isfinite(result.stroke))
    skids = [model.contact_names.index(c) for c in sealab.SKID_CONTACTS]
    fast = speed >= 50.0
    # At 50 m/s the skids are out of the water most of the time (0.65-0.75 in constant-speed
    # runs) and the strokes stay within the stops plus the elastomer's compression.
    assert 1.0 - result.contact_wet[fast][:, skids].mean() > 0.3
    assert -0.4 < result.stroke.min() and result.stroke.max() < model.sus_upper_limit.max()
