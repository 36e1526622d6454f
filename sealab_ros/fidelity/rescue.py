"""Paper 002 (the rescue catamaran with a suspended, articulated platform) beside our model.

Seed ``002_27ad999bc35a5c10.txt``. What is reproduced, and how:

- Section 4 (Tables 2-4, Figs. 12-15): the 0.8 Hz wave-impact inputs of 0.1, 0.25 and 0.4 m,
  "large heave" (both pontoons in phase) and "bow wave", drive the pontoons by displacement, as
  the paper's test-bench model does (3.1: "the determined displacement ... is input ... so that
  the pontoon has a certain motion"): variant ``driven_pontoons`` of ``rescue_catamaran``, the
  lumped model of equation (1). The figure of merit is the RMS vertical acceleration at the
  platform's centre of gravity after the start-up ramp. Grids: Table 2 (damping 294 N s/m
  +-25 %, +-50 %: the table's cells are empty in the seed, the grid is section 4's rule), Table 3
  and Table 4 (stiffness with damping at constant ratio, equation (2)
  ``zeta = c / (2 sqrt(k m))``).
- Tables 6 and 7 (NORDFORSK criteria with and without suspension): the free-floating vessel in
  irregular bow seas, base file against variant ``rigid``; the paper's lab records are not
  available, so the seas are JONSWAP stand-ins (the ``default`` scenario's for the moderate
  waves, Hs 1.60 m at the same steepness for the hard waves).
- Table 8 (pitch and heave with and without the spherical joint): variants ``articulated`` and
  ``arch_fixed`` with driven pontoons (heave and pitch through the wave displacement at the
  front-suspension and rear-hinge stations), bow-wave impacts of 0.05-0.5 m.
- Checks of the paper against its own parameters: equation (2)'s mass, the constant-ratio
  dampings of Tables 3-4, the frequency ratio that decides whether a damping optimum can exist,
  equation (1)'s roll damping term, the text's claim on Tables 6-7, Table 8's arithmetic.
"""
import dataclasses
import math
from pathlib import Path

import numpy as np

from sealab_ros.core import run_summary, seakeeping, waves
from sealab_ros.core.figures import pyplot, save_figure
from sealab_ros.core.model import build_model
from sealab_ros.core.scenario import load_scenario, sea_record
from sealab_ros.core.simulate import simulate
from sealab_ros.fidelity.comparison import Comparison, Goal, PaperResult

PAPER = '002_27ad999bc35a5c10.txt'
TITLE = 'Paper 002: cabin-suspended, articulated rescue catamaran'
VESSEL = 'rescue_catamaran'
G = 9.80665
RAD2DEG = 180.0 / math.pi

# Section 4: the initial suspension, the grid rule and the impact amplitudes.
K_REF = 4500.0                  # N/m per suspension
C_REF = 294.0                   # N s/m per suspension (zeta 0.6)
ZETA_REF = 0.6
DAMPING_STEPS = (0.5, 0.75, 1.0, 1.25, 1.5)     # "increased and decreased by 25 % and 50 %"
C_GRID = tuple(C_REF * s for s in DAMPING_STEPS)  # 147, 220.5, 294, 367.5, 441 (Table 2)
C_OPT_PAPER = 221.0             # section 4.1, large heave
AMPLITUDES = (0.1, 0.25, 0.4)   # m
# Tables 3 and 4 as printed: (stiffness N/m, damping N s/m).
TABLE3 = ((2250.0, 155.0), (3375.0, 190.0), (4500.0, 221.0), (5625.0, 245.0), (6750.0, 270.0))
TABLE4 = ((4500.0, 441.0), (5625.0, 490.0), (6750.0, 538.0), (7875.0, 582.0), (9000.0, 622.0))
# Table 1 masses.
M_PONTOON = 53.5
M_PLATFORM = 43.0

# Tables 6 and 7: (with suspension, without), Table 5 fast-small-craft limit.
TABLE6 = {'rms_vertical_accel_bridge_g': (0.05, 0.057),
          'rms_lateral_accel_bridge_g': (0.052, 0.04), 'rms_roll_deg': (1.559, 1.569)}
TABLE7 = {'rms_vertical_accel_bridge_g': (0.124, 0.145),
          'rms_lateral_accel_bridge_g': (0.085, 0.077), 'rms_roll_deg': (2.5543, 2.5698)}
SUMMARY_KEYS = {'rms_vertical_accel_bridge_g': 'rms_vertical_accel_g',
                'rms_lateral_accel_bridge_g': 'rms_lateral_accel_g',
                'rms_roll_deg': 'rms_roll_deg'}
CRITERIA_UNITS = {'rms_vertical_accel_bridge_g': 'g', 'rms_lateral_accel_bridge_g': 'g',
                  'rms_roll_deg': 'deg'}
# 3.2.1: the tank's moderate and hard waves, average heights 0.42 and 1.60 m.
TANK_WAVES = {'moderate': (0.42, TABLE6, 'Table 6'), 'hard': (1.60, TABLE7, 'Table 7')}

# Table 8: bow-wave amplitude (m) -> (pitch RMS deg with, without; heave amplitude m with,
# without spherical joint).
TABLE8 = {
    0.05: (0.3158, 0.3097, 0.0381, 0.06256), 0.1: (0.6318, 0.6094, 0.07627, 0.12513),
    0.15: (0.9487, 0.9294, 0.11458, 0.18766), 0.2: (1.267, 1.24, 0.153, 0.2502),
    0.25: (1.587, 1.551, 0.19183, 0.3128), 0.3: (1.909, 1.862, 0.23107, 0.3753),
    0.35: (2.234, 2.175, 0.2706, 0.4379), 0.4: (2.563, 2.488, 0.3108, 0.5004),
    0.45: (2.895, 2.803, 0.3516, 0.563), 0.5: (3.233, 3.119, 0.3935, 0.6256)}
# The percentage columns as printed: increase of pitch, reduction of heave (%).
TABLE8_PERCENT = {
    0.05: (1.97, 39.10), 0.1: (3.68, 39.05), 0.15: (2.08, 38.94), 0.2: (2.18, 38.82),
    0.25: (2.32, 38.67), 0.3: (2.52, 38.43), 0.35: (2.71, 38.21), 0.4: (3.01, 37.89),
    0.45: (3.28, 37.55), 0.5: (3.66, 37.10)}
# Stations of the front suspensions and the rear hinges in the articulated layout (vessel file).
ARCH_STATIONS = (0.9, -0.9)
PONTOON_Y = {'left': 0.815, 'right': -0.815}
DRIVEN = {'bodies.pontoon_left.driven': True, 'bodies.pontoon_right.driven': True}


@dataclasses.dataclass(frozen=True)
class RunSettings:
    duration: float             # s
    dt: float                   # internal step, s
    ramp: float                 # half-cosine ramp of the impact input, s
    settle: float               # s left out of the statistics (ramp and transient)
    output_every: int


FULL = RunSettings(duration=30.0, dt=0.001, ramp=2.5, settle=10.0, output_every=5)
QUICK = RunSettings(duration=10.0, dt=0.004, ramp=2.5, settle=5.0, output_every=1)


SUSPENSIONS = ('suspension_left', 'suspension_right')


def _suspension_overrides(stiffness=None, damping=None, names=SUSPENSIONS):
    out = {}
    for name in names:
        if stiffness is not None:
            out[f'elements.{name}.stiffness'] = float(stiffness)
        if damping is not None:
            out[f'elements.{name}.damping'] = float(damping)
            # Keep the semi-active range around the passive value the sweep asks for.
            out[f'elements.{name}.damping_min'] = min(40.0, float(damping))
            out[f'elements.{name}.damping_max'] = max(600.0, float(damping))
    return out


def pontoon_drive(model, case, amplitude, settings, stations=None):
    """(t, u, ud): the impact displacement of section 4 on the driven pontoons.

    Heave-only pontoons (equation (1)) take ``w`` at x = 0 on their centre line. Pontoons with
    pitch (the articulated layout) take the line through ``w`` at the two ``stations`` (front
    suspension, rear hinge): heave = mean, pitch = -(w_f - w_r) / (x_f - x_r) (REP 103: bow down
    positive), so both attachment points move exactly as the input.
    """
    t = np.arange(int(round(settings.duration / settings.dt)) + 1) * settings.dt
    u = np.zeros((len(t), model.n_inputs))
    ud = np.zeros_like(u)
    for side, y in PONTOON_Y.items():
        xs = np.array([0.0] if stations is None else stations)
        field = waves.impact_input(case, amplitude, probe_x=xs, probe_y=np.full(xs.size, y),
                                   t=t, ramp_time=settings.ramp)
        heave = model.input_labels.index(f'driven:pontoon_{side}.heave')
        u[:, heave] = field.displacement.mean(axis=1)
        ud[:, heave] = field.velocity.mean(axis=1)
        if stations is not None:
            pitch = model.input_labels.index(f'driven:pontoon_{side}.pitch')
            span = stations[0] - stations[1]
            u[:, pitch] = -(field.displacement[:, 0] - field.displacement[:, 1]) / span
            ud[:, pitch] = -(field.velocity[:, 0] - field.velocity[:, 1]) / span
    return t, u, ud


def platform_response(model, result, settle):
    """Platform-cg statistics after ``settle`` s: RMS vertical acceleration (m/s^2), heave
    amplitude (half the peak-to-peak, m), RMS pitch and roll (deg), end-stop hits, peak stroke."""
    body = model.spec.body('platform')
    kin = model.point_kinematics(body.name, body.cg)
    keep = result.t >= result.t[0] + settle
    a_z = (result.a @ kin.vertical_q)[keep]
    z = (result.q @ kin.vertical_q + result.inputs @ kin.vertical_u)[keep]
    pitch = (result.q @ kin.pitch_q)[keep]
    roll = (result.q @ kin.roll_q)[keep]
    sus = [i for i, n in enumerate(model.suspension_names) if n.startswith('suspension_')]
    return {'rms_accel': float(seakeeping.rms(a_z - a_z.mean())),
            'heave_amplitude': float(np.ptp(z) / 2.0),
            'rms_pitch_deg': float(seakeeping.rms(pitch - pitch.mean()) * RAD2DEG),
            'rms_roll_deg': float(seakeeping.rms(roll - roll.mean()) * RAD2DEG),
            'end_stop_hits': int(result.end_stop_hits[sus].sum()),
            'peak_stroke': float(np.abs(result.stroke[keep][:, sus]).max())}


def impact_run(case, amplitude, settings, stiffness=None, damping=None, variant='driven_pontoons'):
    """One impact run of the lumped driven-pontoon model (or an articulated-layout variant)."""
    arched = variant in ('articulated', 'arch_fixed')
    overrides = _suspension_overrides(stiffness, damping)
    if arched:
        overrides.update(DRIVEN)
    model = build_model(VESSEL, variant=variant, overrides=overrides)
    t, u, ud = pontoon_drive(model, case, amplitude, settings, ARCH_STATIONS if arched else None)
    result = simulate(model, t, u, ud, output_every=settings.output_every)
    return platform_response(model, result, settings.settle)


def damping_sweep(case, settings):
    """Table 2 / Figs. 12, 14: {amplitude: [response per C_GRID value]} at K_REF."""
    return {a: [impact_run(case, a, settings, K_REF, c) for c in C_GRID] for a in AMPLITUDES}


def stiffness_sweep(case, table, settings, constant_ratio=True):
    """Tables 3, 4 / Figs. 13, 15: {amplitude: [response per row]}; the damping of each row is
    equation (2) at the row's stiffness (``constant_ratio``) or the printed one."""
    k0, c0 = table[0] if table is TABLE4 else (K_REF, C_OPT_PAPER)
    rows = [(k, c0 * math.sqrt(k / k0) if constant_ratio else c) for k, c in table]
    return {a: [impact_run(case, a, settings, k, c) for k, c in rows] for a in AMPLITUDES}


def sweep_grid(case, kind):
    """The x values of a sweep: Table 2's dampings, or Table 3's / Table 4's stiffnesses."""
    if kind == 'damping':
        return list(C_GRID)
    return [k for k, _ in (TABLE3 if case == 'large_heave' else TABLE4)]


def table8_runs(settings, amplitudes):
    """{amplitude: {'articulated': response, 'arch_fixed': response}} for bow-wave impacts."""
    return {a: {v: impact_run('bow_wave', a, settings, variant=v)
                for v in ('articulated', 'arch_fixed')} for a in amplitudes}


def tank_sea_run(kind, variant, quick):
    """Tables 6-7 stand-in: the free vessel (base file or ``rigid``) in a JONSWAP bow sea."""
    base = load_scenario('default')
    hs = TANK_WAVES[kind][0]
    # Same steepness Hs / lambda_p as the default sea: Tp scales with sqrt(Hs).
    tp = base.sea['tp'] * math.sqrt(hs / base.sea['hs'])
    scenario = dataclasses.replace(
        base, vessel=VESSEL + (f':{variant}' if variant else ''), sea=dict(base.sea, hs=hs, tp=tp),
        duration=60.0 if quick else 300.0, internal_dt=0.004 if quick else 0.002)
    model = scenario.model()
    t, u, ud, _ = sea_record(scenario, model)
    result = simulate(model, t, u, ud, output_every=5)
    return run_summary.summarise(result, scenario), tp


def free_impact_run(amplitude, settings, stiffness=None, damping=None):
    """The shipped scenario ``rescue_impact_large_heave`` (free pontoons on their water
    contacts, the impact applied to the water surface at the probes) at one amplitude."""
    base = load_scenario('rescue_impact_large_heave')
    scenario = dataclasses.replace(
        base, vessel=VESSEL, vessel_overrides=_suspension_overrides(stiffness, damping),
        sea=dict(base.sea, amplitude=amplitude), duration=settings.duration,
        internal_dt=settings.dt, ramp_time=settings.ramp)
    model = scenario.model()
    t, u, ud, _ = sea_record(scenario, model)
    result = simulate(model, t, u, ud, output_every=settings.output_every)
    return platform_response(model, result, settings.settle)


def quarter_car_acceleration(k1, m1, m2, k2, c, frequency):
    """Platform acceleration per metre of harmonic input of the heave part of equation (1)
    (one side: pontoon m1 on the pontoon stiffness k1 excited by w, platform share m2 on the
    suspension k2, c): |omega^2 Z_2 / W| from (K - omega^2 M + i omega C) Z = [k1, 0] W."""
    w = 2 * math.pi * frequency
    M = np.diag([m1, m2])
    K = np.array([[k1 + k2, -k2], [-k2, k2]])
    C = np.array([[c, -c], [-c, c]])
    z = np.linalg.solve(K - w * w * M + 1j * w * C, np.array([k1, 0.0]))
    return abs(w * w * z[1])


def quarter_car_interior_optima(k1_values, m1_values, c_values,
                                frequency=waves.IMPACT_FREQUENCY):
    """(k1, m1, argmin c) where the harmonic response of equation (1)'s heave part has its
    minimum over ``c_values`` strictly inside the range (an optimum, not an end)."""
    found = []
    for m1 in m1_values:
        for k1 in k1_values:
            acc = [quarter_car_acceleration(k1, m1, M_PLATFORM / 2, K_REF, c, frequency)
                   for c in c_values]
            i = int(np.argmin(acc))
            if 0 < i < len(c_values) - 1:
                found.append((k1, m1, c_values[i]))
    return found


# Input shapes of period 1 / 0.8 Hz and unit peak, for the input-shape sensitivity (derived).
INPUT_SHAPES = {
    'sine': lambda p: np.sin(2 * math.pi * p),
    'triangle': lambda p: 1.0 - 4.0 * np.abs(p - np.floor(p + 0.5)),
    'rectified sine': lambda p: np.abs(np.sin(math.pi * p)),
    'half-sine pulse, 50 % duty': lambda p: np.where(p % 1.0 < 0.5, np.sin(2 * math.pi * p),
                                                     0.0),
}


def periodic_input_rms(shape, c_per_side, frequency=waves.IMPACT_FREQUENCY, harmonics=200,
                       samples=4096):
    """Steady RMS platform acceleration per metre of a periodic pontoon displacement of the
    lumped heave model (m_2 on 2 k, 2 c; pontoons driven in phase): the input's Fourier
    harmonics W_n (``np.fft.rfft``) through the base-excitation transmissibility,
    RMS^2 = sum_n (n omega)^4 |W_n|^2 T(r_n, zeta)^2 / 2 (Rao eq. 3.68 per harmonic)."""
    phase = np.arange(samples) / samples
    w = INPUT_SHAPES[shape](phase)
    W = np.abs(np.fft.rfft(w - w.mean()))[1:harmonics + 1] * 2.0 / samples
    n = np.arange(1, len(W) + 1)
    omega_n = math.sqrt(2 * K_REF / M_PLATFORM)
    zeta = 2 * c_per_side / (2 * math.sqrt(2 * K_REF * M_PLATFORM))
    r = n * 2 * math.pi * frequency / omega_n
    T2 = (1 + (2 * zeta * r) ** 2) / ((1 - r * r) ** 2 + (2 * zeta * r) ** 2)
    return float(np.sqrt(np.sum((n * 2 * math.pi * frequency) ** 4 * W ** 2 * T2) / 2))


def natural_frequencies(model):
    """Undamped natural frequencies (Hz) of the free dofs: sqrt(eig(M^-1 K)) / 2 pi."""
    return np.sort(np.sqrt(np.abs(np.linalg.eigvals(model.M_inv @ model.K)))) / (2 * math.pi)


def transmissibility(r, zeta):
    """Base-excitation transmissibility of a damped oscillator (Rao, Mechanical Vibrations,
    5th ed., eq. 3.68): T = sqrt((1 + (2 zeta r)^2) / ((1 - r^2)^2 + (2 zeta r)^2))."""
    return math.sqrt((1 + (2 * zeta * r) ** 2) / ((1 - r * r) ** 2 + (2 * zeta * r) ** 2))


def printed_eq1_roll_damping(k, c, inertia, beam):
    """Damping ratio of the platform roll mode of equation (1) with the pontoons held (driven,
    z_1 = w = 0): as printed, the roll row's damper term -(D/2) mu (2 z_0' - z_1l' - z_1r')
    holds no theta', so the mode is undamped; the term consistent with the stiffness term
    (D/2) k (z_1r - z_1l - D theta) is (D/2) mu (z_1r' - z_1l' - D theta'), giving
    zeta = (D^2 mu / 2) / (2 sqrt(I D^2 k / 2))."""
    k_roll = beam ** 2 * k / 2.0
    c_roll_consistent = beam ** 2 * c / 2.0
    return 0.0, c_roll_consistent / (2.0 * math.sqrt(k_roll * inertia))


def _argmin(values):
    return int(np.argmin(values))


def run(out_dir, quick=False):
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    settings = QUICK if quick else FULL
    rows, goals, figures = [], [], []

    # ---------------------------------------------------------------- section 4 sweeps
    sweeps = {
        ('large_heave', 'damping'): damping_sweep('large_heave', settings),
        ('large_heave', 'stiffness'): stiffness_sweep('large_heave', TABLE3, settings),
        ('bow_wave', 'damping'): damping_sweep('bow_wave', settings),
        ('bow_wave', 'stiffness'): stiffness_sweep('bow_wave', TABLE4, settings),
    }
    lh = sweeps[('large_heave', 'damping')]
    optimum = {a: C_GRID[_argmin([r['rms_accel'] for r in lh[a]])] for a in AMPLITUDES}
    step = C_REF * 0.25
    for a in AMPLITUDES:
        rows.append(Comparison('section 4.1, Table 2', f'large heave {a} m', 'damping optimum',
                               'N s/m', C_OPT_PAPER, optimum[a], 'predicted',
                               'argmin of RMS platform acceleration over the Table 2 grid '
                               f'{", ".join(f"{c:g}" for c in C_GRID)}'))
    within = {a: abs(optimum[a] - C_OPT_PAPER) <= step + 1.0 for a in AMPLITUDES}
    goal_detail = ('driven pontoons (the paper\'s method): '
                   + ', '.join(f'{a} m: {optimum[a]:g}' for a in AMPLITUDES)
                   + ' N s/m (RMS falls monotonically with damping: see the frequency-ratio '
                   'check)')
    for (case, kind), sweep in sweeps.items():
        grid = sweep_grid(case, kind)
        label = {'large_heave': 'large heave', 'bow_wave': 'bow wave'}[case]
        where = {('large_heave', 'damping'): 'Table 2 / Fig. 12',
                 ('large_heave', 'stiffness'): 'Table 3 / Fig. 13',
                 ('bow_wave', 'damping'): 'Fig. 14', ('bow_wave', 'stiffness'): 'Table 4 / Fig. 15'
                 }[(case, kind)]
        for a in AMPLITUDES:
            for x, r in zip(grid, sweep[a]):
                rows.append(Comparison(
                    where, f'{label} {a} m, {kind} {x:g}', 'RMS platform vertical accel.',
                    'm/s^2', None, r['rms_accel'], 'predicted',
                    f'end-stop hits {r["end_stop_hits"]}, peak stroke {r["peak_stroke"]:.3f} m'))
    # Fig. 13(a)'s axis (the only figure numbers the seed keeps): 1.90-2.15 m/s^2 at 0.1 m.
    fig13a = [r['rms_accel'] for r in sweeps[('large_heave', 'stiffness')][0.1]]
    rows.append(Comparison('Fig. 13(a) axis', 'large heave 0.1 m, Table 3 rows',
                           'lowest RMS platform accel.', 'm/s^2', 1.90, min(fig13a), 'predicted',
                           'the seed keeps only the axis labels 1.90-2.15 of Fig. 13(a)'))
    rows.append(Comparison('Fig. 13(a) axis', 'large heave 0.1 m, Table 3 rows',
                           'highest RMS platform accel.', 'm/s^2', 2.15, max(fig13a),
                           'predicted', 'axis top (the paper\'s curve lies below it)'))
    # Direction of the trends the text states (no numbers): ratio of the grid's end points.
    for (case, kind), claim in ((('large_heave', 'damping'), 'both ends unfavourable (minimum '
                                 'at 221)'),
                                (('large_heave', 'stiffness'), 'softer is smoother (ratio < 1)'),
                                (('bow_wave', 'damping'), 'more damping helps (ratio > 1)'),
                                (('bow_wave', 'stiffness'), 'softer is smoother (ratio < 1)')):
        for a in AMPLITUDES:
            first, last = sweeps[(case, kind)][a][0], sweeps[(case, kind)][a][-1]
            rows.append(Comparison(
                'section 4 text', f'{case.replace("_", " ")} {a} m, {kind} grid',
                'RMS at lowest / highest grid value', '-', None,
                first['rms_accel'] / last['rms_accel'], 'predicted', f'paper: {claim}'))
    # The paper: at half stiffness the 0.25 and 0.4 m large-heave impacts hit the limit blocks.
    half = sweeps[('large_heave', 'stiffness')]
    for a in AMPLITUDES:
        rows.append(Comparison('section 4.1 text', f'large heave {a} m, k 2250 N/m',
                               'end-stop hits', '-', None, half[a][0]['end_stop_hits'],
                               'predicted', 'paper: "severe collision with the limit block" at '
                               '0.25 and 0.4 m, none stated at 0.1 m'))
    bw = sweeps[('bow_wave', 'damping')][0.4]
    rows.append(Comparison('section 4.2 text', 'bow wave 0.4 m, k 4500 N/m, Table 2 grid',
                           'end-stop hits (all dampings)', '-', None,
                           sum(r['end_stop_hits'] for r in bw), 'predicted',
                           'paper: the dynamic stroke exceeds the limit at 0.4 m'))

    # The shipped scenario's reading (free pontoons, impact on the water surface).
    free = {a: [free_impact_run(a, settings, K_REF, c) for c in C_GRID] for a in AMPLITUDES}
    for a in AMPLITUDES:
        values = [r['rms_accel'] for r in free[a]]
        rows.append(Comparison('section 4.1, Table 2', f'large heave {a} m, free pontoons',
                               'damping optimum', 'N s/m', C_OPT_PAPER,
                               C_GRID[_argmin(values)], 'predicted',
                               'scenario rescue_impact_large_heave (input on the water); RMS '
                               + ', '.join(f'{v:.3g}' for v in values) + ' m/s^2, end-stop '
                               'hits ' + ', '.join(str(r['end_stop_hits']) for r in free[a])))
    free_optimum = {a: C_GRID[_argmin([r['rms_accel'] for r in free[a]])] for a in AMPLITUDES}
    goals.append(Goal('damping optimum within one grid step (73.5 N s/m) of 221 N s/m',
                      all(within.values()), goal_detail + '; free-floating reading: '
                      + ', '.join(f'{a} m: {free_optimum[a]:g}' for a in AMPLITUDES)
                      + ' N s/m (end stops)'))
    free_half = {a: free_impact_run(a, settings, TABLE3[0][0], TABLE3[0][1]) for a in AMPLITUDES}
    for a in AMPLITUDES:
        rows.append(Comparison('section 4.1 text', f'large heave {a} m, k 2250 N/m, free '
                               'pontoons', 'end-stop hits', '-', None,
                               free_half[a]['end_stop_hits'], 'predicted',
                               'paper: collisions at 0.25 and 0.4 m'))

    # ---------------------------------------------------------------- checks of section 4
    for c, zeta in ((C_REF, ZETA_REF), (C_OPT_PAPER, 0.45)):
        implied = (c / (2 * zeta)) ** 2 / K_REF
        rows.append(Comparison('eq. (2)', f'k 4500 N/m, c {c:g} N s/m, zeta {zeta}',
                               'mass m implied by eq. (2)', 'kg', None, implied,
                               'check', 'm = (c / 2 zeta)^2 / k; the paper names no m; Table 1 '
                               'gives m_2 = 43 kg (21.5 kg per suspension), m_1 = 53.5 kg'))
    rows.append(Comparison('eq. (2)', 'k 4500 N/m, c 294 N s/m, m = m_2 / 2 = 21.5 kg',
                           'damping ratio', '-', ZETA_REF,
                           C_REF / (2 * math.sqrt(K_REF * M_PLATFORM / 2)), 'check',
                           'the stated zeta 0.6 needs m = 13.4 kg'))
    rows.append(Comparison('section 4.1', '0.75 x 294 N s/m', 'optimum damping on the grid',
                           'N s/m', C_OPT_PAPER, 0.75 * C_REF, 'check',
                           'the -25 % grid point, printed rounded'))
    for name, table, (k0, c0) in (('Table 3', TABLE3, (K_REF, C_OPT_PAPER)),
                                  ('Table 4', TABLE4, TABLE4[0])):
        for k, c in table:
            rows.append(Comparison(name, f'k {k:g} N/m', 'damping at constant ratio', 'N s/m', c,
                                   c0 * math.sqrt(k / k0), 'check',
                                   f'eq. (2): c = {c0:g} sqrt(k / {k0:g})'))
    rows.append(Comparison('Table 4', 'k 4500 N/m', 'reference damping', 'N s/m', 441.0,
                           1.5 * C_REF, 'check', '"increasing the damping by 50 %" of 294'))
    model = build_model(VESSEL, variant='driven_pontoons')
    f_ours = natural_frequencies(model)
    f_eq1 = math.sqrt(2 * K_REF / M_PLATFORM) / (2 * math.pi)
    rows.append(Comparison('eq. (1), Table 1', 'pontoons driven, k 4500 N/m per side',
                           'platform heave natural frequency', 'Hz', None, f_eq1, 'derived',
                           f'sqrt(2 k / m_2) / 2 pi; our driven model: '
                           f'{", ".join(f"{f:.2f}" for f in f_ours)} Hz (heave, roll)'))
    ratio = waves.IMPACT_FREQUENCY / f_eq1
    rows.append(Comparison('section 4.1', '0.8 Hz impact, k 4500 N/m',
                           'frequency ratio r = f / f_n', '-', None, ratio, 'check',
                           'an interior damping optimum of a harmonic input needs r > sqrt 2 '
                           '= 1.414: below it T = sqrt((1 + (2 zeta r)^2) / ((1 - '
                           'r^2)^2 + (2 zeta r)^2)) (Rao eq. 3.68) falls monotonically with zeta'))
    zetas = [c / (2 * math.sqrt(2 * K_REF * M_PLATFORM)) * 2 for c in C_GRID]
    t_grid = [transmissibility(ratio, z) for z in zetas]
    rows.append(Comparison('section 4.1', '0.8 Hz, Table 2 grid', 'transmissibility at 147 / '
                           '441 N s/m', '-', None, t_grid[0] / t_grid[-1], 'check',
                           'T(147) / T(441) > 1: less damping, more platform acceleration ('
                           + ', '.join(f'{x:.4f}' for x in t_grid) + ')'))
    # Equation (1)'s heave part for any pontoon stiffness k_s1 (the paper gives none): scan.
    k1_scan = np.geomspace(100.0, 1e6, 41 if quick else 161)
    c_scan = np.linspace(20.0, 1000.0, 50 if quick else 197)
    interior = quarter_car_interior_optima(k1_scan, (M_PONTOON, M_PONTOON + 57.0), c_scan)
    rows.append(Comparison('eq. (1)', f'heave part, k_s1 {k1_scan[0]:g}-{k1_scan[-1]:g} N/m '
                           f'({len(k1_scan)} values), m_1 53.5 or 110.5 kg, 0.8 Hz',
                           'cases with an interior damping optimum', '-', None, len(interior),
                           'check', f'c scanned {c_scan[0]:g}-{c_scan[-1]:g} N s/m: a harmonic '
                           '0.8 Hz input never gives a minimum inside the range'
                           + (f'; found at {interior[:3]}' if interior else '')))
    # What the optimum would be for other input shapes of the same period (the paper shows the
    # input only in its Fig. 11, which the seed lacks).
    c_fine = np.linspace(20.0, 1000.0, 197)
    for shape in INPUT_SHAPES:
        values = [periodic_input_rms(shape, c) for c in c_fine]
        best = float(c_fine[_argmin(values)])
        at_end = ' (at the end of the scan: no optimum)' if best in (20.0, 1000.0) else ''
        rows.append(Comparison('section 4.1', f'large heave, 0.8 Hz {shape} input',
                               'damping optimum (lumped heave model)', 'N s/m', C_OPT_PAPER,
                               best, 'derived', 'sensitivity to the unstated input shape; c '
                               'scanned 20-1000 N s/m' + at_end))
    printed, consistent = printed_eq1_roll_damping(K_REF, C_REF, 22.25, 1.63)
    rows.append(Comparison('eq. (1)', 'roll row, pontoons held, c 294 N s/m',
                           'roll-mode damping ratio', '-', printed, consistent, 'check',
                           'printed: the roll row damps 2 z_0\' - z_1l\' - z_1r\' (heave), so '
                           'roll is undamped (paper column); ours: (D/2) mu (z_1r\' - z_1l\' - '
                           'D theta\'), as its stiffness term'))

    # ---------------------------------------------------------------- Tables 6 and 7
    tank = {}
    for kind, (hs, table, name) in TANK_WAVES.items():
        with_s, tp = tank_sea_run(kind, None, quick)
        without, _ = tank_sea_run(kind, 'rigid', quick)
        tank[kind] = (with_s, without)
        for key, (p_with, p_without) in table.items():
            unit = CRITERIA_UNITS[key]
            case = f'{kind} waves (JONSWAP Hs {hs} m, Tp {tp:.2f} s, 135 deg)'
            rows.append(Comparison(name, case + ', with suspension', key, unit, p_with,
                                   with_s[SUMMARY_KEYS[key]], 'predicted',
                                   'lab records not available: a JONSWAP stand-in'))
            rows.append(Comparison(name, case + ', without suspension', key, unit, p_without,
                                   without[SUMMARY_KEYS[key]], 'predicted',
                                   'variant rigid'))
        lat_with, lat_without = table['rms_lateral_accel_bridge_g']
        rows.append(Comparison(name, 'paper, lateral accel.', 'with / without suspension', '-',
                               None, lat_with / lat_without, 'check',
                               f'{lat_with} g / {lat_without} g from the table; the text says '
                               '"all the criteria values ... are lower" with the suspension '
                               '(a ratio below 1)'))
        passed = all(row['passed'] for row in seakeeping.nordforsk_assessment(
            {k: with_s[SUMMARY_KEYS[k]] for k in table}))
        goals.append(Goal(f'{name}: NORDFORSK fast-small-craft criteria met with suspension',
                          passed, ', '.join(f'{k} {with_s[SUMMARY_KEYS[k]]:.3f}'
                                            for k in table)))

    # ---------------------------------------------------------------- Table 8
    t8_amplitudes = (0.05, 0.25, 0.5) if quick else tuple(TABLE8)
    t8 = table8_runs(settings, t8_amplitudes)
    for a in t8_amplitudes:
        p_with, p_without, h_with, h_without = TABLE8[a]
        art, fixed = t8[a]['articulated'], t8[a]['arch_fixed']
        for what, paper, ours, unit, key in (
                ('RMS pitch, with joint', p_with, art['rms_pitch_deg'], 'deg', 'pitch'),
                ('RMS pitch, without joint', p_without, fixed['rms_pitch_deg'], 'deg', 'pitch'),
                ('heave amplitude, with joint', h_with, art['heave_amplitude'], 'm', 'heave'),
                ('heave amplitude, without joint', h_without, fixed['heave_amplitude'], 'm',
                 'heave')):
            rows.append(Comparison('Table 8', f'bow wave {a} m', what, unit, paper, ours,
                                   'predicted', 'variants articulated / arch_fixed, driven '
                                   f'pontoons; end-stop hits {art["end_stop_hits"]} / '
                                   f'{fixed["end_stop_hits"]}'))
        pitch_pct, heave_pct = TABLE8_PERCENT[a]
        rows.append(Comparison('Table 8', f'bow wave {a} m', 'pitch increase (printed)', '%',
                               pitch_pct, 100 * (p_with / p_without - 1), 'check',
                               'recomputed from the printed pitch columns'))
        rows.append(Comparison('Table 8', f'bow wave {a} m', 'heave reduction (printed)', '%',
                               heave_pct, 100 * (1 - h_with / h_without), 'check',
                               'recomputed from the printed heave columns'))
    # The paper's without-joint heave is 1.2512 x the amplitude to 4 digits from 0.05 to 0.5 m:
    # its model is linear there, yet the text has the joint at its stop at 0.45 and 0.5 m.
    gains = [TABLE8[a][3] / a for a in TABLE8]
    rows.append(Comparison('Table 8', '0.05-0.5 m', 'spread of heave / amplitude, without '
                           'joint', '%', None, 100 * (max(gains) - min(gains)) / min(gains),
                           'check', f'{min(gains):.4f}-{max(gains):.4f}: linear in amplitude'))
    # Equation (1) with the pontoons driven in phase cannot amplify the heave more than an
    # undamped suspension does: T <= 1 / (1 - r^2) for r < 1 (Rao eq. 3.68 at zeta = 0).
    rows.append(Comparison('Table 8', 'without joint, 0.05-0.5 m', 'heave amplitude / input '
                           'amplitude', '-', float(np.mean(gains)), 1.0 / (1.0 - ratio ** 2),
                           'check', 'ours: the bound 1 / (1 - r^2) of eq. (1) at 0.8 Hz, k 4500 '
                           'N/m, m_2 43 kg for any damping; the printed gain exceeds it'))
    # Why our bow-wave heave is tiny: the input's phases at the four attachment points.
    lags = [waves.impact_input('bow_wave', 1.0, probe_x=np.array([x]), probe_y=np.array([y]),
                               t=np.zeros(1)).phase_lag[0]
            for x in ARCH_STATIONS for y in PONTOON_Y.values()]
    rows.append(Comparison('Table 8', 'bow wave (waves.impact_input, 135 deg, 0.8 Hz)',
                           'in-phase part of the input at the 4 attachment points', '-', None,
                           float(abs(np.mean(np.exp(-1j * np.array(lags))))), 'derived',
                           'abs(mean(exp(-i lag))): the 2.44 m wave puts the diagonal corners '
                           'half a wavelength apart, so the platform sees almost no heave '
                           'input; the paper\'s 1.25 A heave needs an (unstated) in-phase '
                           'input'))
    roll_art = [t8[a]['articulated']['rms_roll_deg'] for a in t8_amplitudes]
    roll_fix = [t8[a]['arch_fixed']['rms_roll_deg'] for a in t8_amplitudes]
    rows.append(Comparison('Fig. 17(c)', f'bow wave {t8_amplitudes[-1]} m',
                           'RMS roll with / without joint', '-', None, roll_art[-1] / roll_fix[-1],
                           'predicted', 'paper: the joint reduces roll (ratio < 1); no numbers'))
    heave_red = [100 * (1 - t8[a]['articulated']['heave_amplitude']
                        / t8[a]['arch_fixed']['heave_amplitude']) for a in t8_amplitudes]
    goals.append(Goal('Table 8: the spherical joint cuts the platform heave by the paper\'s '
                      '37-39 % (within 10 points)',
                      all(abs(h - TABLE8_PERCENT[a][1]) <= 10.0
                          for a, h in zip(t8_amplitudes, heave_red)),
                      ', '.join(f'{a} m: {h:.1f} %' for a, h in zip(t8_amplitudes, heave_red))))

    figures += _figures(out_dir, sweeps, tank, t8, t8_amplitudes)
    notes = _notes(settings, quick, optimum) + _layout_tables(sweeps, free, tank, t8)
    return PaperResult(PAPER, TITLE, rows, goals, [str(f) for f in figures], notes)


def _notes(settings, quick, optimum):
    return f"""
Runs: {'quick' if quick else 'full'} settings, {settings.duration:g} s at dt {settings.dt:g} s,
half-cosine ramp {settings.ramp:g} s, statistics after {settings.settle:g} s. Impact inputs are
`waves.impact_input` (0.8 Hz sinusoids; bow wave: plane deep-water wave from 135 deg). The
section 4 sweeps drive the pontoons of variant `driven_pontoons` (equation (1)'s lumped model);
Table 8 drives the pontoons of `articulated` / `arch_fixed`; Tables 6-7 float the base vessel
and `rigid` in JONSWAP stand-ins for the tank records. Nothing was fitted on a paper number:
every row is predicted or a check. Damping optimum found on the Table 2 grid (large heave):
{', '.join(f'{a} m -> {c:g} N s/m' for a, c in optimum.items())}.
"""


def _layout_tables(sweeps, free, tank, t8):
    """The measured numbers in the paper's layout (Markdown)."""
    out = []
    amps = ' | '.join(f'{a} m' for a in AMPLITUDES)
    rule = '|---' * (len(AMPLITUDES) + 2) + '|'
    for (case, kind), sweep in sweeps.items():
        title = {('large_heave', 'damping'): 'Table 2 / Fig. 12: large heave, k 4500 N/m',
                 ('large_heave', 'stiffness'): 'Table 3 / Fig. 13: large heave, zeta 0.45',
                 ('bow_wave', 'damping'): 'Fig. 14: bow wave, k 4500 N/m',
                 ('bow_wave', 'stiffness'): 'Table 4 / Fig. 15: bow wave, zeta 0.9'}[
                     (case, kind)]
        out += ['', f'**{title}**: RMS platform vertical acceleration (m/s^2), driven pontoons '
                '(xN: N end-stop hits)', '']
        if kind == 'damping':
            out += [f'| damping (N s/m) | step | {amps} |', rule]
            labels = [(f'{c:g}', f'{100 * (s - 1):+.0f} %') for c, s in zip(C_GRID,
                                                                            DAMPING_STEPS)]
        else:
            table = TABLE3 if case == 'large_heave' else TABLE4
            k0, c0 = table[0] if table is TABLE4 else (K_REF, C_OPT_PAPER)
            out += [f'| stiffness (N/m) | damping printed / eq. (2) | {amps} |', rule]
            labels = [(f'{k:g}', f'{c:g} / {c0 * math.sqrt(k / k0):.1f}') for k, c in table]
        for i, (x, extra) in enumerate(labels):
            cells = ' | '.join(f'{sweep[a][i]["rms_accel"]:.3f}'
                               + (f' x{sweep[a][i]["end_stop_hits"]}'
                                  if sweep[a][i]['end_stop_hits'] else '') for a in AMPLITUDES)
            out.append(f'| {x} | {extra} | {cells} |')
    out += ['', '**Table 2, free-floating reading** (scenario rescue_impact_large_heave: impact '
            'on the water, free pontoons): RMS platform vertical acceleration (m/s^2)', '',
            f'| damping (N s/m) | step | {amps} |', rule]
    for i, (c, step) in enumerate(zip(C_GRID, DAMPING_STEPS)):
        cells = ' | '.join(f'{free[a][i]["rms_accel"]:.3f}'
                           + (f' x{free[a][i]["end_stop_hits"]}' if free[a][i]['end_stop_hits']
                              else '') for a in AMPLITUDES)
        out.append(f'| {c:g} | {100 * (step - 1):+.0f} % | {cells} |')
    for kind, (hs, table, name) in TANK_WAVES.items():
        with_s, without = tank[kind]
        out += ['', f'**{name}** ({kind} waves; ours: JONSWAP stand-in)', '',
                '| seakeeping element | with suspension: paper / ours | without: paper / ours '
                '| criterion |', '|---|---|---|---|']
        for key, (p_with, p_without) in table.items():
            out.append(f'| {key} | {p_with:g} / {with_s[SUMMARY_KEYS[key]]:.3f} | '
                       f'{p_without:g} / {without[SUMMARY_KEYS[key]]:.3f} | '
                       f'{seakeeping.nordforsk_limit(key):g} |')
    out += ['', '**Table 8** (bow waves; ours: variants articulated / arch_fixed, driven '
            'pontoons): paper / ours', '',
            '| amplitude (m) | RMS pitch with joint (deg) | without | heave amplitude with '
            'joint (m) | without | RMS roll with / without (ours, deg) |',
            '|---|---|---|---|---|---|']
    for a in sorted(t8):
        p = TABLE8[a]
        art, fixed = t8[a]['articulated'], t8[a]['arch_fixed']
        out.append(f'| {a:g} | {p[0]:g} / {art["rms_pitch_deg"]:.4f} | '
                   f'{p[1]:g} / {fixed["rms_pitch_deg"]:.4f} | '
                   f'{p[2]:g} / {art["heave_amplitude"]:.5f} | '
                   f'{p[3]:g} / {fixed["heave_amplitude"]:.5f} | '
                   f'{art["rms_roll_deg"]:.2f} / {fixed["rms_roll_deg"]:.2f} |')
    return '\n'.join(out) + '\n'


def _figures(out_dir, sweeps, tank, t8, t8_amplitudes):
    plt = pyplot()
    paths = []
    for (case, kind), sweep in sweeps.items():
        grid = sweep_grid(case, kind)
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.4), constrained_layout=True)
        for ax, a, letter in zip(axes, AMPLITUDES, 'abc'):
            values = [r['rms_accel'] for r in sweep[a]]
            ax.plot(grid, values, 'o-', label='ours')
            hit = [x for x, r in zip(grid, sweep[a]) if r['end_stop_hits']]
            if hit:
                ax.plot(hit, [v for x, v in zip(grid, values) if x in hit], 'rx', ms=9,
                        label='end stop hit')
            if kind == 'damping' and case == 'large_heave':
                ax.axvline(C_OPT_PAPER, color='k', ls='--', lw=0.8, label='paper optimum')
            ax.set_title(f'({letter}) amplitude {a} m')
            ax.set_xlabel('Damping coefficient (N s/m)' if kind == 'damping'
                          else 'Stiffness coefficient (N/m)')
            ax.set_ylabel('RMS of acceleration at the mass centre (m/s$^2$)')
            ax.legend(fontsize=7)
        fig.suptitle(f'{case.replace("_", " ")}: RMS platform acceleration against {kind}')
        paths.append(save_figure(fig, out_dir / f'rescue_{case}_{kind}.png', dpi=90, tight=False))

    fig, axes = plt.subplots(2, 3, figsize=(12, 6), constrained_layout=True)
    for row, (kind, (hs, table, name)) in zip(axes, TANK_WAVES.items()):
        with_s, without = tank[kind]
        for ax, key in zip(row, table):
            x = np.arange(2)
            ax.bar(x - 0.2, table[key], 0.4, label='paper')
            ax.bar(x + 0.2, [with_s[SUMMARY_KEYS[key]], without[SUMMARY_KEYS[key]]], 0.4,
                   label='ours')
            limit = seakeeping.nordforsk_limit(key)
            ax.axhline(limit, color='r', ls='--', lw=0.8, label='criterion')
            ax.set_xticks(x, ['with suspension', 'without'])
            ax.set_title(f'{name} ({kind}): {key}', fontsize=8)
            ax.set_ylabel(CRITERIA_UNITS[key])
            ax.legend(fontsize=7)
    paths.append(save_figure(fig, out_dir / 'rescue_criteria_with_without.png', dpi=90,
                             tight=False))

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), constrained_layout=True)
    amps = sorted(TABLE8)
    for ax, index, key, label in ((axes[0], 0, 'rms_pitch_deg', 'RMS of pitch (deg)'),
                                  (axes[1], 2, 'heave_amplitude', 'Amplitude of heave (m)')):
        ax.plot(amps, [TABLE8[a][index] for a in amps], 'k-', label='paper, with joint')
        ax.plot(amps, [TABLE8[a][index + 1] for a in amps], 'k--', label='paper, without')
        ax.plot(t8_amplitudes, [t8[a]['articulated'][key] for a in t8_amplitudes], 'o-',
                label='ours, with joint')
        ax.plot(t8_amplitudes, [t8[a]['arch_fixed'][key] for a in t8_amplitudes], 's--',
                label='ours, without')
        ax.set_xlabel('Amplitude of bow waves (m)')
        ax.set_ylabel(label)
        ax.legend(fontsize=7)
    fig.suptitle('Table 8: bow-wave response with and without the spherical joint')
    paths.append(save_figure(fig, out_dir / 'rescue_table8_spherical_joint.png', dpi=90,
                             tight=False))
    return paths
