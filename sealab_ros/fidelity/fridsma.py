"""Paper 001: the Fridsma planing hull with a spring-mounted cabin, Tables 3, 4 and 7.

Source: 001_db0d17d84c1baa18.txt (Dynamic motions of the cabin mounted on the mono-hull planing
boat using suspension system in waves). Fr 1.2 (U = Fr sqrt(g L) = 4.603 m/s, L = 1.5 m),
regular head waves of H/b 0.111 and 0.222 (b = 0.3 m) and lambda/L 1, 2, 3, 4, 6.

What the tables are. Tables 3, 4 and 7 give heave (m) and pitch (deg) as *double amplitudes*
(crest to trough): Table 2 labels the same case (lambda/L 2, H/b 0.222) "Double amplitude"
with 0.043 m / 4.9 deg, Table 3 gives 0.044 m / 4.88 deg, and in the longest wave (lambda 9 m
= 6 L) Table 3's heave is 0.072 m against a wave height of 0.0666 m: a heave amplitude of
0.072 m would be an RAO of 2.2 in a wave six hull lengths long, which the hull must follow.

Encounter frequency in head seas (deep water): omega = sqrt(g k), k = 2 pi / lambda,
omega_e = omega + k U (e.g. Lloyd, Seakeeping, 1989, eq. 3.31, heading 180 deg).

Hull model (the paper gives no hydrodynamic coefficients: it uses STAR-CCM+). Planing-hull strip
theory in its relative-motion form (Zarnick 1978; Faltinsen 2005, Hydrodynamics of High-Speed
Marine Vehicles, eqs. 9.13-9.15): the water force on a strip of length dx is

    f = k' (eta - w) + c' (D/Dt)(eta - w),     D/Dt = d/dt - U d/dx (following the water),

with eta the wave elevation and w the hull's vertical displacement at the strip. ``D eta/Dt``
is the earth-fixed vertical velocity of the surface (not the rate seen by the moving hull), so
this module feeds the contacts ``WaveField.vertical_velocity`` as the elevation rate. k' is the
hydrostatic rho g b plus the dynamic (planing) lift, c' the 2-D radiation damping plus the
speed term U dm_a/dx. The five 0.24 m strips of fridsma_cabin.yaml and its added mass (von
Karman rho pi b^2 / 8 over the wetted length, end-reduced) are kept; two numbers are fitted on
the bare-hull Table 3 only (:func:`calibrate`): the strip damping c' and the strip stiffness
k'. The strips lift off when their force would pull (the water_contact lift_off), which happens
at H/b 0.222 in short waves, so every table value is a time-domain run with lift-off.

Tables 4 (rigid cabin, variant rigid_cabin) and 7 (suspended cabin, K 115 N/m and C 9 N s/m
per suspension) are then predicted with nothing tuned. The consistency checks of Table 7
against the paper's own suspension parameters use the exact base-excitation ratio of
equations (12)-(17): with l1 = l2 the cabin heave sees only the hull heave and the cabin pitch
only the hull pitch, |Z/z| = |(2K + i w 2C) / (2K - M w^2 + i w 2C)| (Rao, Mechanical
Vibrations, 5th ed., eq. 3.68), the same for pitch with 2 K l^2, 2 C l^2 and I.
"""
import dataclasses
import math
from pathlib import Path

import numpy as np
import scipy.optimize
import yaml

from sealab_ros.core import linear_analysis, waves
from sealab_ros.core.errors import InputError
from sealab_ros.core.figures import pyplot, save_figure
from sealab_ros.core.model import VesselModel, build_model
from sealab_ros.core.scenario import startup_ramp
from sealab_ros.core.simulate import simulate
from sealab_ros.core.vessel_file import parse_vessel, vessel_path
from sealab_ros.fidelity.comparison import Comparison, Goal, PaperResult

PAPER = '001_db0d17d84c1baa18.txt'
TITLE = 'Paper 001: Fridsma planing hull with a suspended cabin (Tables 3, 4, 7)'
VESSEL = 'fridsma_cabin'
LENGTH = 1.5                    # Table 1, L (m)
BEAM = 0.3                      # Table 1, b (m)
FROUDE = 1.2
LAMBDA_RATIOS = (1.0, 2.0, 3.0, 4.0, 6.0)
HEIGHT_RATIOS = (0.111, 0.222)

# Paper tables, double amplitudes: {H/b: (heave m per lambda/L, pitch deg per lambda/L)}.
TABLE3 = {0.111: ((0.004, 0.025, 0.039, 0.037, 0.035), (0.82, 2.99, 3.07, 2.20, 1.53)),
          0.222: ((0.008, 0.044, 0.072, 0.073, 0.072), (1.59, 4.88, 5.81, 4.39, 2.82))}
TABLE4 = {0.111: ((0.004, 0.014, 0.039, 0.045, 0.039), (0.64, 2.04, 3.81, 3.32, 1.91)),
          0.222: ((0.007, 0.027, 0.069, 0.091, 0.081), (1.19, 3.68, 6.61, 6.63, 3.86))}
TABLE7 = {0.111: ((0.001, 0.008, 0.009, 0.009, 0.008), (0.24, 1.48, 1.55, 1.49, 1.37)),
          0.222: ((0.001, 0.018, 0.018, 0.019, 0.017), (0.35, 2.88, 2.93, 3.32, 2.69))}
TABLE2_MEDIUM = (0.043, 4.9)    # phi_2 (medium mesh), double amplitude, lambda/L 2, H/b 0.222
TABLE6 = dict(l1=0.36, l2=0.36, K=115.0, C1=9.0, C2=9.0)
# Conclusions: reduction of the suspended cabin's motion, percent.
CONCLUSION_HEAVE_RANGE = (32.0, 85.0)
CONCLUSION_PITCH_RANGE = (10.0, 78.0)
CONCLUSION_AT_LAMBDA_1 = {'heave': {0.111: 75.0, 0.222: 85.0},
                          'pitch': {0.111: 70.0, 0.222: 78.0}}
# Last printed digit of the tables: half a unit is their rounding.
ROUNDING = {'heave': 0.0005, 'pitch': 0.005}
# Goal thresholds of the issue, and its tolerance.
GOAL_MIN = {'heave': 0.005, 'pitch': 0.5}
GOAL_TOLERANCE = 0.25
# Table 7 is taken as consistent with Table 6 where it lies within this factor of the band the
# base-excitation ratio allows on the paper's own hull motions (Tables 3 and 4).
CONSISTENCY_FACTOR = 1.25

# The strip estimate before the fit (the vessel file's earlier values): hydrostatic rho g b dx
# and ~50 N s/m of damping per strip. The full run refits from here.
PRIOR = (50.0, 724.0)
STRIPS = ('bottom_1', 'bottom_2', 'bottom_3', 'bottom_4', 'bottom_5')
STRIP_LENGTH = 0.24             # the vessel file's five strips over the 1.2 m wetted length
CABIN_CG = (0.0, 0.0, 0.4243)
QUANTITIES = ('heave', 'pitch')


@dataclasses.dataclass(frozen=True)
class Timing:
    """Time-domain settings: internal step, start-up ramp, settling and measuring spans (s)."""
    dt: float
    ramp: float
    settle: float
    measure_periods: int

    def duration(self, omega_e):
        return self.ramp + self.settle + self.measure_periods * 2 * math.pi / omega_e


# The suspended cabin's mode (0.57 Hz, damping ratio 0.14) decays by e in ~2 s: 10 s of
# settling leave < 1 % of the start-up transient; the hull modes are damped far more.
FULL = Timing(dt=0.002, ramp=2.0, settle=10.0, measure_periods=4)
QUICK = Timing(dt=0.004, ramp=2.0, settle=8.0, measure_periods=3)


def speed():
    """U = Fr sqrt(g L) (m/s)."""
    return FROUDE * math.sqrt(waves.G * LENGTH)


def encounter_frequency(lambda_ratio, forward_speed=None):
    """Head-sea encounter frequency omega_e = omega + k U (rad/s), omega = sqrt(g 2 pi/lambda)."""
    lam = np.asarray(lambda_ratio, float) * LENGTH
    if np.any(~np.isfinite(lam)) or np.any(lam <= 0):
        raise InputError('fridsma.encounter_frequency', 'lambda_ratio', lambda_ratio,
                         'must be finite and > 0')
    omega = np.sqrt(waves.G * 2 * np.pi / lam)
    return waves.encounter_frequency(omega, speed() if forward_speed is None else forward_speed,
                                     math.pi)


def hull_overrides(damping, stiffness):
    """Dotted overrides setting every bottom strip's damping (N s/m) and stiffness (N/m)."""
    out = {}
    for name in STRIPS:
        out[f'elements.{name}.damping'] = float(damping)
        out[f'elements.{name}.stiffness'] = float(stiffness)
    return out


def strip_coefficients(model):
    """(damping, stiffness) of the bottom strips as the vessel file holds them."""
    index = [model.contact_names.index(name) for name in STRIPS]
    c, k = model.con_c0[index], model.con_k0[index]
    if np.ptp(c) > 0 or np.ptp(k) > 0:
        raise InputError(model.source, 'elements.bottom_*', (c.tolist(), k.tolist()),
                         'the Table 3 fit sets one damping and one stiffness for all strips')
    return float(c[0]), float(k[0])


def head_sea_inputs(model, height, wavelength, t, ramp):
    """(u, ud): elevation at the probes and its earth-fixed rate D eta/Dt (see module doc)."""
    field = waves.evaluate(waves.regular_wave(height, wavelength=wavelength), t,
                           model.probe_xy[:, 0], model.probe_xy[:, 1],
                           speed=model.reference_speed)
    r, r_dot = startup_ramp(t, ramp)
    u = np.zeros((len(t), model.n_inputs))
    ud = np.zeros_like(u)
    u[:, :model.n_probes] = field.elevation * r[:, None]
    ud[:, :model.n_probes] = (field.vertical_velocity * r[:, None]
                              + field.elevation * r_dot[:, None])
    return u, ud


@dataclasses.dataclass
class Run:
    """Double amplitudes of one regular-wave run (heave m, pitch deg) and what the run did."""
    hull: tuple
    cabin: tuple | None
    dry_fraction: float          # share of strip-samples lifted off while measuring
    solver: str


def regular_wave_run(model, height, lambda_ratio, timing):
    """Time-domain run in one regular head wave; crest-to-trough over whole encounter periods."""
    omega_e = float(encounter_frequency(lambda_ratio, model.reference_speed))
    t = np.arange(0.0, timing.duration(omega_e), timing.dt)
    u, ud = head_sea_inputs(model, height, lambda_ratio * LENGTH, t, timing.ramp)
    result = simulate(model, t, u, ud)
    measure = t >= t[-1] - timing.measure_periods * 2 * math.pi / omega_e

    def double_amplitudes(body):
        heave = result.dof(f'{body}.heave')[measure]
        pitch = result.dof(f'{body}.pitch')[measure]
        return float(np.ptp(heave)), float(np.degrees(np.ptp(pitch)))
    cabin = double_amplitudes('cabin') if 'cabin.heave' in model.dof_labels else None
    return Run(hull=double_amplitudes('hull'), cabin=cabin,
               dry_fraction=float(1.0 - result.contact_wet[measure].mean()),
               solver=result.solver)


#: The paper's CFD runs: "1000 time steps with a time-step size of 0.005 s".
PAPER_RUN_S = 5.0


def run_from_rest(model, height, lambda_ratio, duration=PAPER_RUN_S, since=0.0, dt=0.002):
    """A run as short as the paper's, started from rest in the full wave (no ramp); double
    amplitudes over ``[since, duration]`` (s). The paper does not state its measuring window:
    this is the check of whether its short runs explain Table 7 (they do not, see
    docs/fidelity_fridsma.md), not a prediction."""
    t = np.arange(0.0, duration + 0.5 * dt, dt)
    u, ud = head_sea_inputs(model, height, lambda_ratio * LENGTH, t, 0.0)
    result = simulate(model, t, u, ud)
    keep = t >= since

    def double_amplitudes(body):
        return (float(np.ptp(result.dof(f'{body}.heave')[keep])),
                float(np.degrees(np.ptp(result.dof(f'{body}.pitch')[keep]))))
    cabin = double_amplitudes('cabin') if 'cabin.heave' in model.dof_labels else None
    return Run(hull=double_amplitudes('hull'), cabin=cabin,
               dry_fraction=float(1.0 - result.contact_wet[keep].mean()), solver=result.solver)


def linear_double_amplitudes(model, height, lambda_ratio):
    """{dof label: double amplitude (m, deg)} of the linear model, no lift-off.

    Frequency response at omega_e with the strips excited by k' eta + c' D eta/Dt, where
    D eta/Dt = i omega eta (earth-fixed, wave frequency omega): q = (K - w_e^2 M + i w_e C)^-1
    (E_u + i omega E_v) eta. Exact where no strip lifts off; the time-domain check of it.
    """
    k = 2 * math.pi / (lambda_ratio * LENGTH)
    omega = math.sqrt(waves.G * k)
    omega_e = float(encounter_frequency(lambda_ratio, model.reference_speed))
    eta = np.zeros(model.n_inputs, complex)
    eta[:model.n_probes] = 0.5 * height * np.exp(1j * k * model.probe_xy[:, 0])
    dynamic = model.K - omega_e ** 2 * model.M + 1j * omega_e * model.C
    q = np.linalg.solve(dynamic, (model.E_u + 1j * omega * model.E_v) @ eta)
    return {label: float(2 * abs(q[i]) * (math.degrees(1) if label.endswith('pitch') else 1))
            for i, label in enumerate(model.dof_labels)}


def table_runs(model, timing):
    """{H/b: [Run per lambda/L]} over the paper's grid."""
    return {hb: [regular_wave_run(model, hb * BEAM, lr, timing) for lr in LAMBDA_RATIOS]
            for hb in HEIGHT_RATIOS}


def _log_misfit(runs):
    res = []
    for hb in HEIGHT_RATIOS:
        for j, run in enumerate(runs[hb]):
            for q in range(2):
                res.append(math.log(run.hull[q] / TABLE3[hb][q][j]))
    return np.array(res)


def calibrate(timing=FULL, start=PRIOR):
    """Fit the strip damping and stiffness on the bare-hull Table 3 (20 numbers).

    Least squares on log(ours / paper) of the heave and pitch double amplitudes (log: the
    small short-wave motions count as much as the large ones), every value a time-domain run
    with lift-off. The misfit has a long flat valley along c'/k' ~ 0.085 s with kinks where
    strips start to lift off, where gradient steps stall, so: a coarse grid
    (``scipy.optimize.brute``, quick runs, around ``start``) and then Nelder-Mead
    (``scipy.optimize.minimize``) on the sum of squares at ``timing``.
    Returns (damping N s/m, stiffness N/m, rms log misfit, minimize result).
    """
    scale = np.array([100.0, 1000.0])       # N s/m, N/m: the simplex works on O(1) numbers

    def misfit(p, run_timing):
        c, k = np.asarray(p) * scale
        if c <= 0 or k <= 0:
            return 1e6
        model = build_model(VESSEL, variant='bare_hull', overrides=hull_overrides(c, k))
        return float(np.sum(_log_misfit(table_runs(model, run_timing)) ** 2))
    c0, k0 = start
    grid = (slice(c0 / scale[0], 5 * c0 / scale[0], c0 / scale[0]),
            slice(k0 / scale[1], 3.5 * k0 / scale[1], 0.5 * k0 / scale[1]))
    first = scipy.optimize.brute(misfit, grid, args=(QUICK,), finish=None)
    fit = scipy.optimize.minimize(misfit, first, args=(timing,), method='Nelder-Mead',
                                  options=dict(xatol=5e-3, fatol=1e-4, initial_simplex=[
                                      first, first * [1.1, 1.0], first * [1.0, 1.1]]))
    c, k = fit.x * scale
    return float(c), float(k), float(math.sqrt(fit.fun / (4 * len(LAMBDA_RATIOS)))), fit


def driven_hull_model():
    """The suspended cabin with the hull's heave and pitch as inputs (base excitation)."""
    path = vessel_path(VESSEL)
    with open(path, encoding='utf-8') as handle:
        raw = yaml.safe_load(handle)
    raw.setdefault('variants', {})['driven_hull'] = {
        'description': 'hull motion prescribed (base excitation of the cabin)',
        'drive_bodies': ['hull']}
    return VesselModel(parse_vessel(raw, source=path, variant='driven_hull'))


def suspension_ratio(omega_e, model=None):
    """(|cabin heave / hull heave|, |cabin pitch / hull pitch|) at each omega_e (rad/s)."""
    model = driven_hull_model() if model is None else model
    omega_e = np.atleast_1d(np.asarray(omega_e, float))
    heave_in = model.input_labels.index('driven:hull.heave')
    pitch_in = model.input_labels.index('driven:hull.pitch')
    heave = linear_analysis.transmissibility(model, omega_e, heave_in, 'cabin', CABIN_CG)
    response = linear_analysis.frequency_response(model, omega_e)
    pitch = np.abs(response[:, model.dof_index('cabin.pitch'), pitch_in])
    return heave, pitch


def base_excitation_ratio(omega, stiffness, damping, inertia):
    """|(k + i w c) / (k - m w^2 + i w c)| (Rao, Mechanical Vibrations, eq. 3.68)."""
    omega = np.asarray(omega, float)
    return np.abs((stiffness + 1j * omega * damping)
                  / (stiffness - inertia * omega ** 2 + 1j * omega * damping))


def consistency(hb, quantity, j, ratio):
    """(consistent, low, high): Table 7 against ratio x the paper's hull motion (Tables 3, 4)."""
    q = QUANTITIES.index(quantity)
    hulls = (TABLE3[hb][q][j], TABLE4[hb][q][j])
    low = ratio * min(hulls) / CONSISTENCY_FACTOR - ROUNDING[quantity]
    high = ratio * max(hulls) * CONSISTENCY_FACTOR + ROUNDING[quantity]
    value = TABLE7[hb][q][j]
    return bool(low <= value <= high), low, high


def least_heave_reduction(hb, j, ratio):
    """Least heave reduction against the rigid cabin (percent) that a cabin on the stated
    suspension allows at case (hb, j): its heave at ``ratio`` (the base-excitation ratio at
    omega_e) times the hull's, the hull at the most Tables 3-4 allow (their larger value plus
    its rounding, times CONSISTENCY_FACTOR) and the rigid cabin at the least Table 4 allows
    (less its rounding): the most generous reading of the paper's own numbers."""
    hull = max(TABLE3[hb][0][j], TABLE4[hb][0][j]) + ROUNDING['heave']
    return reduction(ratio * hull * CONSISTENCY_FACTOR, TABLE4[hb][0][j] - ROUNDING['heave'])


def reduction(suspended, baseline):
    """Reduction of the cabin motion, percent: 100 (1 - suspended / baseline)."""
    return 100.0 * (1.0 - suspended / baseline)


def _case(hb, lr):
    return f'H/b {hb}, lambda/L {lr:g}'


def _unit(quantity):
    return 'm' if quantity == 'heave' else 'deg'


def _table_rows(comparisons, table, paper, runs, body, status, label):
    for hb in HEIGHT_RATIOS:
        for j, lr in enumerate(LAMBDA_RATIOS):
            run = runs[hb][j]
            values = run.hull if body == 'hull' else run.cabin
            note = f'{run.solver}, {100 * run.dry_fraction:.0f} % of strip time dry'
            for q, quantity in enumerate(QUANTITIES):
                comparisons.append(Comparison(
                    table, _case(hb, lr), f'{label} {quantity} double amplitude',
                    _unit(quantity), None if paper is None else paper[hb][q][j],
                    values[q], status, note))


def run(out_dir, quick=False):
    """Paper 001 against the model: writes PNGs into out_dir, returns the PaperResult."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    timing = QUICK if quick else FULL
    comparisons = []
    goals = []
    bare = build_model(VESSEL, variant='bare_hull')
    rigid = build_model(VESSEL, variant='rigid_cabin')
    suspended = build_model(VESSEL)
    damping, stiffness = strip_coefficients(bare)
    rho, g = bare.spec.water_density, bare.gravity
    hydrostatic = rho * g * BEAM * STRIP_LENGTH

    # --- the hull coefficients: fitted on Table 3 (the vessel file holds the fit)
    comparisons.append(Comparison(
        'Table 3 fit', 'bare hull, all 10 cases', 'strip damping c\'', 'N s/m', None, damping,
        'fitted', f'one value for the five strips; {5 * damping:.0f} N s/m in total'))
    comparisons.append(Comparison(
        'Table 3 fit', 'bare hull, all 10 cases', 'strip stiffness k\' / (rho g b dx)', '-',
        None, stiffness / hydrostatic, 'fitted',
        f'k\' = {stiffness:.0f} N/m per strip; 1 = hydrostatic only, the rest is planing lift'))
    if not quick:
        c_fit, k_fit, rms, fit = calibrate(timing)
        comparisons.append(Comparison(
            'Table 3 fit', 'refit now (full run)', 'strip damping c\'', 'N s/m', damping,
            c_fit, 'derived', f'paper column = vessel file; from the prior {PRIOR[0]:g} N s/m,'
            f' grid + {fit.nfev} Nelder-Mead runs, rms log misfit {rms:.3f}'))
        comparisons.append(Comparison(
            'Table 3 fit', 'refit now (full run)', 'strip stiffness k\'', 'N/m', stiffness,
            k_fit, 'derived', f'paper column = vessel file; from the prior {PRIOR[1]:g} N/m'))

    bare_runs = table_runs(bare, timing)
    rigid_runs = table_runs(rigid, timing)
    suspended_runs = table_runs(suspended, timing)
    _table_rows(comparisons, 'Table 3', TABLE3, bare_runs, 'hull', 'fitted', 'bare hull')
    _table_rows(comparisons, 'Table 4', TABLE4, rigid_runs, 'hull', 'predicted', 'rigid cabin')
    _table_rows(comparisons, 'Table 7', TABLE7, suspended_runs, 'cabin', 'predicted',
                'suspended cabin')
    _table_rows(comparisons, 'Fig. 13', None, suspended_runs, 'hull', 'derived',
                'hull under the suspended cabin')
    misfit = _log_misfit(bare_runs)
    rms_table3 = float(np.sqrt(np.mean(misfit ** 2)))

    # --- what the tables are, and the encounter frequencies
    omega_e = encounter_frequency(LAMBDA_RATIOS)
    for j, lr in enumerate(LAMBDA_RATIOS):
        comparisons.append(Comparison(
            'section 5', f'lambda/L {lr:g}', 'encounter frequency omega + k U', 'rad/s', None,
            float(omega_e[j]), 'derived', f'{omega_e[j] / (2 * math.pi):.2f} Hz'))
    comparisons.append(Comparison(
        'Tables 2, 3', _case(0.222, 2), 'bare-hull heave: Table 2 "double amplitude" (paper) '
        'against Table 3', 'm', TABLE2_MEDIUM[0], TABLE3[0.222][0][1], 'check',
        'same case: Table 3 lists double amplitudes'))
    comparisons.append(Comparison(
        'Tables 2, 3', _case(0.222, 2), 'bare-hull pitch: Table 2 "double amplitude" (paper) '
        'against Table 3', 'deg', TABLE2_MEDIUM[1], TABLE3[0.222][1][1], 'check',
        'same case: Table 3 lists double amplitudes'))
    long_wave = bare_runs[0.222][-1].hull[0] / (0.222 * BEAM)
    comparisons.append(Comparison(
        'Table 3', _case(0.222, 6), 'bare-hull heave / wave height (double amplitudes)', '-',
        TABLE3[0.222][0][-1] / (0.222 * BEAM), long_wave, 'check',
        'near 1 in a wave 6 L long; read as amplitudes the paper would be 2.16'))

    # --- the static load of the suspension
    cabin_mass = suspended.spec.body('cabin').mass
    per_spring = cabin_mass * g / (2 * TABLE6['K'])
    total = cabin_mass * g / TABLE6['K']
    deck_gap = 0.5125 - 0.05 / 2 - 0.1875        # Table 1: Z_cg,cabin - h_c/2 - h
    sag = suspended.static_deflection['suspension_front']
    comparisons.append(Comparison(
        'Table 6', 'K 115 N/m per spring (eq. 12: K [Z_r1 + Z_r2])',
        'static deflection under the cabin weight', 'm', None, sag, 'check',
        f'M g / (2 K) = {per_spring:.3f} m; the model carries it as spring preload and moves '
        'about static equilibrium, as eqs. (12)-(18) (no gravity term) do'))
    comparisons.append(Comparison(
        'Table 6', 'if K were 115 N/m in total', 'static deflection under the cabin weight',
        'm', None, total, 'check', 'M g / K'))
    comparisons.append(Comparison(
        'Table 1', 'cabin bottom above deck', 'free space for the springs', 'm', None,
        deck_gap, 'check', f'{deck_gap:.2f} m < {per_spring:.2f} m: the springs need a '
        'preload (free length > 1 m) or the cabin rests on the deck'))
    wn_heave = math.sqrt(2 * TABLE6['K'] / cabin_mass)
    cabin_inertia = suspended.spec.body('cabin').pitch_inertia
    pitch_k = TABLE6['K'] * (TABLE6['l1'] ** 2 + TABLE6['l2'] ** 2)
    pitch_c = TABLE6['C1'] * TABLE6['l1'] ** 2 + TABLE6['C2'] * TABLE6['l2'] ** 2
    wn_pitch = math.sqrt(pitch_k / cabin_inertia)
    comparisons.append(Comparison(
        'Table 6', 'cabin on its springs, hull fixed', 'heave natural frequency sqrt(2K/M)',
        'rad/s', None, wn_heave, 'derived',
        f'damping ratio {2 * TABLE6["C1"] / (2 * math.sqrt(2 * TABLE6["K"] * cabin_mass)):.3f};'
        f' every omega_e is above sqrt(2) omega_n = {math.sqrt(2) * wn_heave:.2f} rad/s'))
    comparisons.append(Comparison(
        'Table 6', 'cabin on its springs, hull fixed', 'pitch natural frequency '
        'sqrt(K (l1^2 + l2^2) / I)', 'rad/s', None, wn_pitch, 'derived',
        f'damping ratio {pitch_c / (2 * math.sqrt(pitch_k * cabin_inertia)):.3f}'))

    # --- Table 7 against the ratio a base-excited spring-damper allows
    ratio_heave, ratio_pitch = suspension_ratio(omega_e)
    ratios = {'heave': ratio_heave, 'pitch': ratio_pitch}
    consistent = {}
    for hb in HEIGHT_RATIOS:
        for j, lr in enumerate(LAMBDA_RATIOS):
            for q, quantity in enumerate(QUANTITIES):
                ok, low, high = consistency(hb, quantity, j, ratios[quantity][j])
                consistent[(hb, quantity, j)] = ok
                t7, t3, t4 = TABLE7[hb][q][j], TABLE3[hb][q][j], TABLE4[hb][q][j]
                comparisons.append(Comparison(
                    'Tables 7/4, eqs. (12)-(17)', _case(hb, lr),
                    f'cabin / hull {quantity}: Table 7 / Table 4 (paper) against |Z/z| '
                    f'of K, C, M at omega_e', '-', t7 / t4, float(ratios[quantity][j]),
                    'check',
                    f'Table 7 / Table 3 = {t7 / t3:.3f}; Table 7 = {t7:g} against the '
                    f'allowed {max(low, 0):.4g}..{high:.4g}: '
                    f'{"consistent" if ok else "INCONSISTENT"}'))

    # --- the conclusions' reduction percentages, from the paper's own tables
    for quantity, q in (('heave', 0), ('pitch', 1)):
        for hb in HEIGHT_RATIOS:
            stated = CONCLUSION_AT_LAMBDA_1[quantity][hb]
            for name, base in (('Table 4 (rigid)', TABLE4), ('Table 3 (bare)', TABLE3)):
                comparisons.append(Comparison(
                    'Conclusions', f'H/b {hb}, lambda/L 1',
                    f'{quantity} reduction: stated (paper) against Table 7 vs {name}', '%',
                    stated, reduction(TABLE7[hb][q][0], base[hb][q][0]), 'check'))
        stated = CONCLUSION_HEAVE_RANGE if quantity == 'heave' else CONCLUSION_PITCH_RANGE
        for name, base in (('Table 4 (rigid)', TABLE4), ('Table 3 (bare)', TABLE3)):
            values = [reduction(TABLE7[hb][q][j], base[hb][q][j])
                      for hb in HEIGHT_RATIOS for j in range(len(LAMBDA_RATIOS))]
            for end, stated_end, value in (('lowest', stated[0], min(values)),
                                           ('highest', stated[1], max(values))):
                comparisons.append(Comparison(
                    'Conclusions', 'all cases', f'{end} {quantity} reduction: stated (paper) '
                    f'against Table 7 vs {name}', '%', stated_end, value, 'check'))

    # --- the least heave reduction a cabin on K, C allows on the paper's own hull motions
    least = {}
    for hb in HEIGHT_RATIOS:
        for j, lr in enumerate(LAMBDA_RATIOS):
            least[(hb, j)] = least_heave_reduction(hb, j, float(ratio_heave[j]))
            comparisons.append(Comparison(
                'Tables 7/4, eqs. (12)-(17)', _case(hb, lr),
                'heave reduction against the rigid cabin: Table 7 vs 4 (paper) against the '
                'least a cabin on K, C allows', '%',
                reduction(TABLE7[hb][0][j], TABLE4[hb][0][j]), least[(hb, j)], 'check',
                'hull at the most Tables 3-4 allow (rounding, x the consistency factor), '
                'rigid cabin at the least Table 4 allows'))

    # --- our reductions (suspended cabin against the rigid cabin), predicted
    ours_reduction = {'heave': [], 'pitch': []}
    for hb in HEIGHT_RATIOS:
        for j, lr in enumerate(LAMBDA_RATIOS):
            for q, quantity in enumerate(QUANTITIES):
                value = reduction(suspended_runs[hb][j].cabin[q], rigid_runs[hb][j].hull[q])
                ours_reduction[quantity].append(value)
                comparisons.append(Comparison(
                    'Conclusions', _case(hb, lr),
                    f'{quantity} reduction, suspended against rigid cabin', '%',
                    reduction(TABLE7[hb][q][j], TABLE4[hb][q][j]), value, 'predicted',
                    'paper column from its Tables 7 and 4'))

    # --- goals
    goal_rows = []
    for hb in HEIGHT_RATIOS:
        for j, lr in enumerate(LAMBDA_RATIOS):
            for q, quantity in enumerate(QUANTITIES):
                paper = TABLE7[hb][q][j]
                if paper > GOAL_MIN[quantity] and consistent[(hb, quantity, j)]:
                    ours = suspended_runs[hb][j].cabin[q]
                    goal_rows.append((hb, lr, quantity, paper, ours, (ours - paper) / paper))
    passed = bool(goal_rows) and all(abs(r[5]) <= GOAL_TOLERANCE for r in goal_rows)
    detail = '; '.join(f'{r[2]} {_case(r[0], r[1])}: {r[4]:.4g} vs {r[3]:g} ({100 * r[5]:+.0f} %)'
                       for r in goal_rows)
    excluded = sum(1 for hb in HEIGHT_RATIOS for j in range(len(LAMBDA_RATIOS))
                   for quantity in QUANTITIES
                   if TABLE7[hb][QUANTITIES.index(quantity)][j] > GOAL_MIN[quantity]
                   and not consistent[(hb, quantity, j)])
    goals.append(Goal(
        'cabin heave and pitch within 25 % of Table 7 where > 0.005 m / 0.5 deg and consistent',
        passed, f'{len(goal_rows)} cells qualify ({excluded} above the thresholds are '
        f'inconsistent with Table 6): {detail}'))
    low, high = min(ours_reduction['heave']), max(ours_reduction['heave'])
    goals.append(Goal(
        'heave reduction range of the suspended cabin within the paper\'s 32-85 %',
        bool(CONCLUSION_HEAVE_RANGE[0] <= low and high <= CONCLUSION_HEAVE_RANGE[1]),
        f'ours {low:.0f}-{high:.0f} % (suspended cabin against rigid cabin, all 10 cases); '
        f'at lambda/L 1 a cabin on the stated K, C heaves at least '
        f'{min(least[(hb, 0)] for hb in HEIGHT_RATIOS):.0f} % less than the rigid cabin on '
        f'the paper\'s own hull motions, so a range consistent with Table 6 cannot end at '
        f'{CONCLUSION_HEAVE_RANGE[1]:.0f} % (its upper end is Table 7\'s inconsistent '
        f'lambda/L 1 cells)'))

    figures = _figures(out_dir, bare_runs, rigid_runs, suspended_runs, omega_e, ratios)
    notes = _notes(timing, damping, stiffness, hydrostatic, rms_table3, sag, deck_gap,
                   consistent, quick)
    return PaperResult(PAPER, TITLE, comparisons, goals, figures, notes)


def _figures(out_dir, bare_runs, rigid_runs, suspended_runs, omega_e, ratios):
    plt = pyplot()
    paths = []
    lam = np.array(LAMBDA_RATIOS)
    series = (('bare hull (Table 3)', TABLE3, bare_runs, 'hull', 'tab:blue', 'o'),
              ('rigid cabin (Table 4)', TABLE4, rigid_runs, 'hull', 'tab:orange', 's'),
              ('suspended cabin (Table 7)', TABLE7, suspended_runs, 'cabin', 'tab:green', '^'))
    for hb, number in zip(HEIGHT_RATIOS, (15, 16)):
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for q, (ax, quantity) in enumerate(zip(axes, QUANTITIES)):
            for label, table, runs, body, colour, marker in series:
                ours = [getattr(r, body)[q] for r in runs[hb]]
                ax.plot(lam, ours, '-', color=colour, label=f'ours: {label.split(" (")[0]}')
                ax.plot(lam, table[hb][q], marker, color=colour, fillstyle='none',
                        linestyle='none', label=f'paper {label.split("(")[1][:-1]}')
            ax.set_xlabel('lambda / L')
            ax.set_ylabel(f'{quantity} double amplitude [{_unit(quantity)}]')
            ax.set_title(f'({"ab"[q]}) {quantity}, H/b {hb}, Fr {FROUDE}')
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        paths.append(str(save_figure(fig, out_dir / f'fridsma_fig{number}_hb{hb}.png')))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    grid = np.linspace(0.7, 8.0, 200)
    curve_heave, curve_pitch = suspension_ratio(encounter_frequency(grid))
    for q, (ax, quantity, curve) in enumerate(zip(axes, QUANTITIES, (curve_heave, curve_pitch))):
        ax.semilogy(grid, curve, 'k-', label='|cabin/hull| of K 115, C 9 per spring')
        for hb, marker in zip(HEIGHT_RATIOS, ('o', 's')):
            ax.semilogy(lam, np.array(TABLE7[hb][q]) / np.array(TABLE4[hb][q]), marker,
                        color='tab:red', fillstyle='none', label=f'paper T7/T4, H/b {hb}')
            ax.semilogy(lam, np.array(TABLE7[hb][q]) / np.array(TABLE3[hb][q]), marker,
                        color='tab:blue', fillstyle='none', label=f'paper T7/T3, H/b {hb}')
        ax.set_xlabel('lambda / L (omega_e = omega + k U, Fr 1.2)')
        ax.set_ylabel(f'cabin / hull {quantity}')
        ax.set_title(f'({"ab"[q]}) {quantity}: Table 7 against the suspension it states')
        ax.grid(alpha=0.3, which='both')
    axes[0].legend(fontsize=7)
    paths.append(str(save_figure(fig, out_dir / 'fridsma_table7_consistency.png')))
    return paths


def _notes(timing, damping, stiffness, hydrostatic, rms, sag, deck_gap, consistent, quick):
    bad = sorted(f'{quantity} {_case(hb, LAMBDA_RATIOS[j])}'
                 for (hb, quantity, j), ok in consistent.items() if not ok)
    return f"""
**Tables.** Tables 3, 4 and 7 are double amplitudes (crest to trough): Table 2 calls the same
case "double amplitude" and the long-wave heave is the wave height (rows 'check').

**Route.** Time domain with lift-off for every cell (dt {timing.dt} s, {timing.ramp} s ramp,
{timing.settle} s settling, {timing.measure_periods} encounter periods measured
{"(quick)" if quick else ""}): at H/b 0.222 in waves of 1-3 L the bottom strips leave the water
for part of each cycle, so the linear frequency response is not exact there. Encounter frequency
omega_e = omega + k U, U = Fr sqrt(g L) = {speed():.3f} m/s.

**Hull (fitted on Table 3 only).** Planing strip theory, relative-motion form (Zarnick 1978;
Faltinsen 2005 ch. 9): per 0.24 m strip f = k' (eta - w) + c' (D eta/Dt - w'), with the
earth-fixed surface velocity as D eta/Dt. Fitted: c' = {damping:.1f} N s/m and
k' = {stiffness:.0f} N/m per strip ({stiffness / hydrostatic:.2f} x hydrostatic rho g b dx:
planing lift), rms log misfit {rms:.3f} over the 20 Table 3 numbers. Added mass stays the
vessel file's von Karman estimate. Tables 4 and 7 are predictions with these values.

**Static load.** Equation (12) writes K [Z_r1 + Z_r2]: K = 115 N/m is per spring (230 N/m in
total). The cabin's weight compresses each spring by M g / (2 K) = {sag:.2f} m (1.40 m if 115
were the total), against {deck_gap:.2f} m of space between deck and cabin (Table 1). The model
(like eqs. (12)-(18), which have no gravity term) carries the weight as spring preload and
integrates about static equilibrium.

**Table 7 against its own suspension.** With l1 = l2 the cabin heave follows only the hull
heave, |Z/z| = |(2K + i w 2C) / (2K - M w^2 + i w 2C)|; every omega_e is above sqrt(2) omega_n,
so the ratio must fall as the waves shorten. The paper's cabin/hull ratio does the opposite
(heave: Table 7 is ~0.018 m at lambda/L 2-6 while the allowed ratio rises from 0.11 to 0.73).
Cells outside {CONSISTENCY_FACTOR:g} x the band the ratio allows on the paper's own hull
motions (Tables 3 and 4, +- rounding): {', '.join(bad)}.
"""
