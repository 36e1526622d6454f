"""Paper 002 rows of ``sealab fidelity`` (sealab_ros.fidelity.rescue), one test per row whose
tolerance is honest: the paper's own arithmetic to its printed rounding, the model against the
closed-form transmissibility it must obey, and the predictions that have a paper number with a
stated meaning (the Fig. 13(a) axis, the end-stop remark of section 4.1).

Rows with no honest tolerance are not tested here: Tables 6-7 (our seas are stand-ins for lab
records the paper does not publish) and Table 8's predicted columns (the paper's bow-wave input
is not defined in the text; ours misses its heave by two orders of magnitude, see the report).
"""
import math

import numpy as np
import pytest

from sealab_ros.fidelity import rescue
from sealab_ros.fidelity.comparison import Comparison

SETTINGS = rescue.QUICK
OMEGA = 2 * math.pi * 0.8


# ------------------------------------------------------------------ the paper's own arithmetic
@pytest.mark.parametrize('table, k0c0', [(rescue.TABLE3, (4500.0, 221.0)),
                                         (rescue.TABLE4, (4500.0, 441.0))])
def test_tables_3_and_4_dampings_follow_eq2_to_their_rounding(table, k0c0):
    """c = c_0 sqrt(k / k_0) at constant zeta: the printed values are within 1 % (they are
    rounded down by up to 2.1 N s/m, 245 against 247.1)."""
    k0, c0 = k0c0
    for k, printed in table:
        assert printed == pytest.approx(c0 * math.sqrt(k / k0), rel=0.01), k


def test_table2_grid_and_optimum_are_section_4s_rule():
    assert rescue.C_GRID == pytest.approx((147.0, 220.5, 294.0, 367.5, 441.0))
    assert math.floor(rescue.C_GRID[1] + 0.5) == rescue.C_OPT_PAPER     # 220.5 rounded up
    assert rescue.TABLE4[0][1] == 1.5 * rescue.C_REF           # "increasing the damping by 50 %"
    assert 0.6 * 0.75 == pytest.approx(0.45)                   # zeta at 221 N s/m, section 4.1


def test_eq2_implies_a_mass_table_1_does_not_have():
    implied = [(c / (2 * z)) ** 2 / rescue.K_REF for c, z in ((294.0, 0.6), (221.0, 0.45))]
    assert implied == pytest.approx([13.34, 13.40], abs=0.005)
    for mass in (rescue.M_PLATFORM, rescue.M_PLATFORM / 2, rescue.M_PONTOON):
        assert min(abs(m - mass) for m in implied) > 8.0


def printed_half_unit(value):
    """Half a unit of the last printed decimal of a table entry (0.153 -> 0.0005)."""
    decimals = len(repr(value).split('.')[1]) if '.' in repr(value) else 0
    return 0.5 * 10.0 ** -decimals


def ratio_percent_tolerance(top, bottom, pct):
    """How far 100 top / bottom can move with the printed rounding of both values and of the
    percentage itself."""
    return 100 * (printed_half_unit(top) / bottom
                  + top * printed_half_unit(bottom) / bottom ** 2) + printed_half_unit(pct)


@pytest.mark.parametrize('amplitude', sorted(rescue.TABLE8))
def test_table8_percentage_columns_follow_from_its_values(amplitude):
    """To the rounding of the printed entries (the 0.2 m heave, 0.153 m with three decimals
    where its neighbours have four or five, is the loosest: 38.85 % against 38.82 %)."""
    p_with, p_without, h_with, h_without = rescue.TABLE8[amplitude]
    pitch_pct, heave_pct = rescue.TABLE8_PERCENT[amplitude]
    assert 100 * (p_with / p_without - 1) == pytest.approx(
        pitch_pct, abs=ratio_percent_tolerance(p_with, p_without, pitch_pct))
    assert 100 * (1 - h_with / h_without) == pytest.approx(
        heave_pct, abs=ratio_percent_tolerance(h_with, h_without, heave_pct))


def test_table8_heave_gain_exceeds_what_eq1_allows_at_0_8_hz():
    gains = [rescue.TABLE8[a][3] / a for a in rescue.TABLE8]
    assert max(gains) - min(gains) < 0.001                      # linear in amplitude
    r = 0.8 / (math.sqrt(2 * rescue.K_REF / rescue.M_PLATFORM) / (2 * math.pi))
    assert min(gains) > 1.0 / (1.0 - r * r) + 0.1               # 1.251 against 1.137


def test_printed_eq1_roll_row_has_no_roll_damping():
    printed, consistent = rescue.printed_eq1_roll_damping(4500.0, 294.0, 22.25, 1.63)
    assert printed == 0.0
    # zeta = c D^2 / 2 / (2 sqrt(I k D^2 / 2)) = 294 * 1.3285 / (2 sqrt(22.25 * 5977.8))
    assert consistent == pytest.approx(0.5354, abs=1e-4)


# ------------------------------------------------------------------ why no interior optimum
def test_harmonic_response_of_eq1_heave_part_is_monotone_in_damping():
    """One damper, a harmonic input and an otherwise undamped model: Sherman-Morrison makes
    |Z(c)|^2 = (a^2 + w^2 c^2 b^2) / (1 + w^2 c^2 g^2), monotone in c, for every k_s1."""
    found = rescue.quarter_car_interior_optima(np.geomspace(100.0, 1e6, 25), (53.5, 110.5),
                                               np.linspace(20.0, 1000.0, 40))
    assert found == []


def test_input_shape_decides_whether_an_optimum_exists():
    c = np.linspace(20.0, 1000.0, 99)
    sine = [rescue.periodic_input_rms('sine', x) for x in c]
    triangle = [rescue.periodic_input_rms('triangle', x) for x in c]
    assert np.all(np.diff(sine) < 0)                            # harmonic: more is better
    best = c[int(np.argmin(triangle))]
    assert 100.0 < best < 900.0                                 # harmonics: an inside optimum


def test_periodic_sine_rms_is_the_transmissibility_formula():
    r = 0.8 / (math.sqrt(2 * rescue.K_REF / rescue.M_PLATFORM) / (2 * math.pi))
    zeta = 2 * 221.0 / (2 * math.sqrt(2 * rescue.K_REF * rescue.M_PLATFORM))
    expected = OMEGA ** 2 * rescue.transmissibility(r, zeta) / math.sqrt(2)
    assert rescue.periodic_input_rms('sine', 221.0) == pytest.approx(expected, rel=1e-9)


# ------------------------------------------------------------------ the simulated rows
@pytest.fixture(scope='module')
def large_heave_01():
    """Table 2 grid, large heave 0.1 m, driven pontoons (quick settings)."""
    return [rescue.impact_run('large_heave', 0.1, SETTINGS, rescue.K_REF, c)
            for c in rescue.C_GRID]


def test_driven_large_heave_matches_the_closed_form_transmissibility(large_heave_01):
    """In-phase driven pontoons excite the lumped model's heave only: RMS = A w^2 T / sqrt 2
    (Rao eq. 3.68) with r = 0.8 Hz / sqrt(2 k / m_2), zeta = 2 c / (2 sqrt(2 k m_2))."""
    r = 0.8 / (math.sqrt(2 * rescue.K_REF / rescue.M_PLATFORM) / (2 * math.pi))
    for c, run in zip(rescue.C_GRID, large_heave_01):
        zeta = 2 * c / (2 * math.sqrt(2 * rescue.K_REF * rescue.M_PLATFORM))
        expected = 0.1 * OMEGA ** 2 * rescue.transmissibility(r, zeta) / math.sqrt(2)
        assert run['rms_accel'] == pytest.approx(expected, rel=0.01), c
        assert run['end_stop_hits'] == 0


def test_damping_optimum_row_is_the_end_of_the_grid_not_221(large_heave_01):
    """The goal row, measured: with the stated sinusoid the optimum is 441 N s/m (two grid
    steps from the paper's 221); the paper's optimum does not follow from its input."""
    values = [run['rms_accel'] for run in large_heave_01]
    assert np.all(np.diff(values) < 0)
    assert rescue.C_GRID[int(np.argmin(values))] == 441.0


def test_fig13a_axis_holds_the_reference_point():
    """Fig. 13(a) spans 1.90-2.15 m/s^2 (the only numbers of the figure in the seed): the
    reference row (4500 N/m, 221 N s/m, 0.1 m) predicted inside it."""
    run = rescue.impact_run('large_heave', 0.1, SETTINGS, 4500.0, 221.0)
    assert 1.90 <= run['rms_accel'] <= 2.15


def test_half_stiffness_hits_the_blocks_at_0_25_and_0_4_m_only_free_pontoons():
    """Section 4.1: at 50 % stiffness the 0.25 and 0.4 m impacts collide with the limit block.
    The free-floating reading (the shipped scenario) reproduces it; the driven one does not
    (its strokes stay under 0.12 m: a row of the report)."""
    hits = {a: rescue.free_impact_run(a, SETTINGS, *rescue.TABLE3[0])['end_stop_hits']
            for a in rescue.AMPLITUDES}
    assert hits[0.1] == 0 and hits[0.25] > 0 and hits[0.4] > 0


def test_articulated_arch_takes_the_differential_stroke():
    """Bow wave 0.25 m on driven pontoons: welded, the arch drives the front suspensions into
    their stops; on its ball joint it rolls and they stay free."""
    articulated = rescue.impact_run('bow_wave', 0.25, SETTINGS, variant='articulated')
    fixed = rescue.impact_run('bow_wave', 0.25, SETTINGS, variant='arch_fixed')
    assert articulated['end_stop_hits'] == 0 < fixed['end_stop_hits']
    assert articulated['peak_stroke'] < 0.5 * fixed['peak_stroke']


def test_comparison_rows_carry_a_known_status():
    row = Comparison('Table 3', 'k 2250 N/m', 'damping at constant ratio', 'N s/m', 155.0,
                     221.0 * math.sqrt(0.5), 'check')
    assert row.relative_difference == pytest.approx(156.27 / 155.0 - 1, abs=1e-4)
