"""Paper 001 (Fridsma hull with a suspended cabin): the fidelity module's rows and checks.

One quick run (time domain, dt 4 ms, ~6 s) feeds the row tests; the checks of the paper
against its own parameters use the exact linear frequency-domain route.
"""
import math

import numpy as np
import pytest

from sealab_ros.core.errors import InputError
from sealab_ros.core.model import build_model
from sealab_ros.fidelity import fridsma
from sealab_ros.fidelity.fridsma import (HEIGHT_RATIOS, LAMBDA_RATIOS, TABLE3, TABLE4, TABLE6,
                                         TABLE7)

G = 9.80665


@pytest.fixture(scope='module')
def quick(tmp_path_factory):
    return fridsma.run(tmp_path_factory.mktemp('f001'), quick=True)


def _row(result, table, hb, lr, quantity_start):
    case = f'H/b {hb}, lambda/L {lr:g}'
    rows = [c for c in result.comparisons if c.table == table and c.case == case
            and c.quantity.startswith(quantity_start)]
    assert len(rows) == 1, (table, case, quantity_start, rows)
    return rows[0]


def _cells(lambdas=LAMBDA_RATIOS):
    return [(hb, lr, q) for hb in HEIGHT_RATIOS for lr in lambdas for q in ('heave', 'pitch')]


# ------------------------------------------------------------------ set-up of the paper

def test_encounter_frequency_is_omega_plus_k_u_in_head_seas():
    u = 1.2 * math.sqrt(G * 1.5)
    for lr, expected in zip(LAMBDA_RATIOS, fridsma.encounter_frequency(LAMBDA_RATIOS)):
        k = 2 * math.pi / (lr * 1.5)
        assert expected == pytest.approx(math.sqrt(G * k) + k * u, rel=1e-12)
    assert float(fridsma.encounter_frequency(4.0)) == pytest.approx(8.024, abs=1e-3)


def test_encounter_frequency_refuses_a_non_positive_wavelength():
    with pytest.raises(InputError, match='lambda_ratio'):
        fridsma.encounter_frequency(0.0)


def test_static_load_of_115_n_per_m_springs_is_carried_as_preload():
    model = build_model('fridsma_cabin')
    cabin = model.spec.body('cabin').mass
    assert model.static_deflection['suspension_front'] == pytest.approx(
        cabin * G / (2 * TABLE6['K']), rel=1e-9)
    assert model.static_deflection['suspension_front'] > 0.30   # the deck gap of Table 1
    # Each spring carries half the weight as preload; the motion is about that equilibrium.
    assert model.sus_static_force[0] == pytest.approx(cabin * G / 2, rel=1e-9)


def test_cabin_to_hull_ratio_is_the_base_excitation_formula():
    omega = np.linspace(1.0, 30.0, 40)
    heave, pitch = fridsma.suspension_ratio(omega)
    cabin = build_model('fridsma_cabin').spec.body('cabin')
    assert heave == pytest.approx(fridsma.base_excitation_ratio(
        omega, 2 * TABLE6['K'], 2 * TABLE6['C1'], cabin.mass), rel=1e-9)
    l2 = TABLE6['l1'] ** 2
    assert pitch == pytest.approx(fridsma.base_excitation_ratio(
        omega, 2 * TABLE6['K'] * l2, 2 * TABLE6['C1'] * l2, cabin.pitch_inertia), rel=1e-9)


def test_table7_cabin_to_hull_ratio_runs_against_the_stated_suspension():
    """Above sqrt(2) omega_n the allowed ratio falls as waves shorten; the paper's rises."""
    heave, _ = fridsma.suspension_ratio(fridsma.encounter_frequency(LAMBDA_RATIOS))
    assert np.all(np.diff(heave) > 0)                      # lambda/L 1 -> 6: omega_e falls
    for hb in HEIGHT_RATIOS:
        paper = np.array(TABLE7[hb][0]) / np.array(TABLE4[hb][0])
        assert paper[1] > paper[-1]                         # lambda/L 2 above lambda/L 6
        assert paper[-1] < heave[-1] / 3                    # lambda/L 6: a third of the allowed


def test_table7_cells_consistent_with_table6():
    ratios = dict(zip(('heave', 'pitch'), fridsma.suspension_ratio(
        fridsma.encounter_frequency(LAMBDA_RATIOS))))
    above = {(hb, lr, q) for hb, lr, q in _cells()
             if TABLE7[hb][('heave', 'pitch').index(q)][LAMBDA_RATIOS.index(lr)]
             > fridsma.GOAL_MIN[q]}
    consistent = {(hb, lr, q) for hb, lr, q in above if fridsma.consistency(
        hb, q, LAMBDA_RATIOS.index(lr), ratios[q][LAMBDA_RATIOS.index(lr)])[0]}
    # (0.111, 4, heave): 0.009 m just below the allowed 0.00909 m.
    assert consistent == {(0.111, 3.0, 'heave'), (0.222, 3.0, 'heave'), (0.222, 4.0, 'heave'),
                          (0.111, 6.0, 'pitch'), (0.222, 6.0, 'pitch')}


def test_no_cabin_on_the_stated_suspension_ends_its_heave_reduction_at_85_percent():
    """The conclusions' 32-85 % ends at Table 7's lambda/L 1 cells: on the paper's own hull
    motions, read as generously as their rounding allows, a cabin on K, C heaves at least 92 %
    less than the rigid cabin there; in the longer waves the least falls well below 85 %."""
    ratio, _ = fridsma.suspension_ratio(fridsma.encounter_frequency(LAMBDA_RATIOS))
    for hb in HEIGHT_RATIOS:
        least = [fridsma.least_heave_reduction(hb, j, ratio[j])
                 for j in range(len(LAMBDA_RATIOS))]
        assert least[0] == pytest.approx(92.0, abs=0.5)
        assert least[0] > fridsma.CONCLUSION_HEAVE_RANGE[1]
        assert fridsma.reduction(TABLE7[hb][0][0], TABLE4[hb][0][0]) < least[0]
        assert max(least[1:]) < 80.0 and least[-1] < 10.0
    # By hand, H/b 0.111: 0.049 x (0.004 + 0.0005) x 1.25 against 0.004 - 0.0005.
    assert fridsma.least_heave_reduction(0.111, 0, ratio[0]) == pytest.approx(
        100.0 * (1.0 - ratio[0] * 0.0045 * 1.25 / 0.0035))


def test_conclusions_heave_against_rigid_pitch_against_bare_hull():
    for hb, stated in fridsma.CONCLUSION_AT_LAMBDA_1['heave'].items():
        assert fridsma.reduction(TABLE7[hb][0][0], TABLE4[hb][0][0]) == pytest.approx(
            stated, abs=1.0)
    for hb, stated in fridsma.CONCLUSION_AT_LAMBDA_1['pitch'].items():
        assert fridsma.reduction(TABLE7[hb][1][0], TABLE3[hb][1][0]) == pytest.approx(
            stated, abs=1.0)
        assert abs(fridsma.reduction(TABLE7[hb][1][0], TABLE4[hb][1][0]) - stated) > 7.0


# ------------------------------------------------------------------ the model's route

def test_linear_route_equals_time_domain_where_no_strip_lifts_off():
    model = build_model('fridsma_cabin', variant='bare_hull')
    run = fridsma.regular_wave_run(model, 0.222 * 0.3, 6.0, fridsma.QUICK)
    assert run.dry_fraction == 0.0
    linear = fridsma.linear_double_amplitudes(model, 0.222 * 0.3, 6.0)
    assert run.hull[0] == pytest.approx(linear['hull.heave'], rel=0.01)
    assert run.hull[1] == pytest.approx(linear['hull.pitch'], rel=0.01)


@pytest.mark.parametrize('lr', [1.0, 2.0, 3.0])
def test_lift_off_changes_the_short_wave_answer(quick, lr):
    model = build_model('fridsma_cabin', variant='bare_hull')
    linear = fridsma.linear_double_amplitudes(model, 0.222 * 0.3, lr)
    changes = []
    for quantity in ('heave', 'pitch'):
        row = _row(quick, 'Table 3', 0.222, lr, f'bare hull {quantity}')
        assert 'stepwise' in row.note
        changes.append(abs(row.ours / linear[f'hull.{quantity}'] - 1))
    assert max(changes) > 0.10


def test_vessel_file_holds_the_table3_least_squares_fit():
    model = build_model('fridsma_cabin', variant='bare_hull')
    c, k = fridsma.strip_coefficients(model)

    def misfit(c, k):
        m = build_model('fridsma_cabin', variant='bare_hull',
                        overrides=fridsma.hull_overrides(c, k))
        return float(np.sum(fridsma._log_misfit(fridsma.table_runs(m, fridsma.QUICK)) ** 2))
    best = misfit(c, k)
    for scale_c, scale_k in ((1.1, 1.0), (0.9, 1.0), (1.0, 1.1), (1.0, 0.9)):
        assert misfit(c * scale_c, k * scale_k) > best


# ------------------------------------------------------------------ rows of the quick run

@pytest.mark.parametrize('hb, lr, quantity', _cells(LAMBDA_RATIOS[1:]))
def test_table3_fitted_within_20_percent_from_lambda_2(quick, hb, lr, quantity):
    row = _row(quick, 'Table 3', hb, lr, f'bare hull {quantity}')
    assert row.status == 'fitted'
    assert abs(row.relative_difference) < 0.20


@pytest.mark.parametrize('hb, lr, quantity', _cells(LAMBDA_RATIOS[2:]))
def test_table4_predicted_within_35_percent_from_lambda_3(quick, hb, lr, quantity):
    row = _row(quick, 'Table 4', hb, lr, f'rigid cabin {quantity}')
    assert row.status == 'predicted'
    assert abs(row.relative_difference) < 0.35


# Where strips lift off (H/b 0.222, lambda/L 1 and 2) the hull motion is not one harmonic and
# its slow part rings the 0.57 Hz cabin mode: the cabin's double amplitude there depends on the
# window (0.0004-0.0007 m at lambda/L 1), so no single ratio holds.
WET_CELLS = [(0.111, lr) for lr in LAMBDA_RATIOS] + [(0.222, lr) for lr in (3.0, 4.0, 6.0)]


@pytest.mark.parametrize('hb, lr', WET_CELLS)
def test_suspended_cabin_follows_hull_by_the_base_excitation_ratio(quick, hb, lr):
    ratios = dict(zip(('heave', 'pitch'), fridsma.suspension_ratio(
        fridsma.encounter_frequency(lr))))
    for quantity, ratio in ratios.items():
        cabin = _row(quick, 'Table 7', hb, lr, f'suspended cabin {quantity}')
        hull = _row(quick, 'Fig. 13', hb, lr, f'hull under the suspended cabin {quantity}')
        assert ' 0 % of strip time dry' in hull.note
        assert cabin.ours / hull.ours == pytest.approx(ratio[0], rel=0.02)


# The five cells the goal keeps (Table 7 above 0.005 m / 0.5 deg and consistent with Table 6).
# Strict xfails: measured misses of the goal (quick and full runs alike).
@pytest.mark.parametrize('hb, lr, quantity', [
    (0.222, 4.0, 'heave'), (0.222, 6.0, 'pitch'),
    pytest.param(0.111, 3.0, 'heave', marks=pytest.mark.xfail(
        strict=True, reason='-32 %: bare hull 18 % low in the fit; Table 7 > T x hull')),
    pytest.param(0.222, 3.0, 'heave', marks=pytest.mark.xfail(
        strict=True, reason='-32 %: Table 7 above T x hull at lambda/L 3')),
    pytest.param(0.111, 6.0, 'pitch', marks=pytest.mark.xfail(
        strict=True, reason='-26 %: hull pitch 8 % low at lambda/L 6 (Table 3 fit)'))])
def test_table7_consistent_cells_within_25_percent(quick, hb, lr, quantity):
    row = _row(quick, 'Table 7', hb, lr, f'suspended cabin {quantity}')
    assert row.status == 'predicted'
    assert abs(row.relative_difference) <= fridsma.GOAL_TOLERANCE


def test_goals_are_measured_on_the_rows(quick):
    first, second = quick.goals
    assert '5 cells qualify' in first.detail
    heave = [c.ours for c in quick.comparisons
             if c.quantity == 'heave reduction, suspended against rigid cabin']
    assert len(heave) == 10
    assert f'ours {min(heave):.0f}-{max(heave):.0f} %' in second.detail
    assert second.passed == (min(heave) >= 32 and max(heave) <= 85)
    assert 'heaves at least 92 % less than the rigid cabin' in second.detail


def test_figures_are_pngs_in_the_paper_layout(quick):
    assert len(quick.figures) == 3
    for path in quick.figures:
        with open(path, 'rb') as handle:
            assert handle.read(8) == b'\x89PNG\r\n\x1a\n'


def test_the_papers_5_s_runs_do_not_explain_table7():
    """Started from rest in the full wave and read over the whole 5 s, as short as the
    paper's CFD runs, the cabin keeps its 0.6 Hz mode's start-up transient: the short-wave
    cell rises (steady 0.0052 m at lambda/L 2, H/b 0.222), but in the 9 m wave the cabin still
    follows the hull, four times Table 7's 0.017 m."""
    model = build_model(fridsma.VESSEL)
    height = 0.222 * fridsma.BEAM
    short = fridsma.run_from_rest(model, height, 2.0)
    long_wave = fridsma.run_from_rest(model, height, 6.0)
    assert short.cabin[0] == pytest.approx(0.0084, rel=0.05)
    assert long_wave.cabin[0] == pytest.approx(0.0666, rel=0.05)
    assert long_wave.cabin[0] > 3.5 * TABLE7[0.222][0][LAMBDA_RATIOS.index(6.0)]
