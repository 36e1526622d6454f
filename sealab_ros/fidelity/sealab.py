"""Paper 000: SEALAB, aero-hydro mechanics of a three-wings jumping vehicle (Carcaterra,
Scorrano & Pepe), reproduced on ``config/vessels/sealab_three_wing.yaml``.

The paper gives no numbers (no parameter table, no eigenvalue, no critical speed); what it
states is a model and three qualitative results. This module builds each of them:

1. **The linear three-wing model, equations (1)-(7).** :func:`paper_matrices` assembles the
   paper's descriptor form ``H x' + G x = F`` directly from the vessel file's parameters (not
   from :mod:`sealab_ros.core.model`), with the foils' quasi-steady ``F = A q' + B q`` of
   equation (2); the eigenvalues ``mu`` of ``G^-1 H`` give the roots ``lambda = -1 / mu`` (from
   ``(lambda H + G) v = 0``), compared with the state-matrix roots of the core model. Root loci
   are traced over suspension stiffness, suspension damping and speed, and a stability
   boundary (the hydrofoil position of pitch divergence) is found with ``brentq``.
2. **Intermittent skid contact above a critical speed** (section 4, last paragraphs). A speed
   sweep of constant-speed runs in the 10 kn JONSWAP sea of ``sealab_cruise``; the critical
   speed is where the contact-loss fraction crosses :data:`CONTACT_LOSS_THRESHOLD`
   (:func:`contact_loss_fraction`), refined with ``brentq`` on the simulation itself.
3. **The acceleration run to 50 m/s** (Figs. 3-5): a speed programme through ``simulate(...,
   speed=...)`` with the sea evaluated along the accelerating track.

Where the printed equations cannot give what the paper says of them, a ``check`` row shows the
numbers (equation (7) as printed drops the suspension coupling, see :func:`paper_matrices`).
"""
import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import scipy.integrate
import scipy.linalg
import scipy.optimize
import scipy.stats

from sealab_ros.core import linear_analysis, waves
from sealab_ros.core.errors import InputError
from sealab_ros.core.figures import pyplot, save_figure
from sealab_ros.core.model import build_model
from sealab_ros.core.scenario import load_scenario
from sealab_ros.core.simulate import simulate
from sealab_ros.core.vessel_file import load_vessel
from sealab_ros.fidelity.comparison import Comparison, Goal, PaperResult

PAPER = '000_4433912f760e7a9f.txt'
TITLE = 'SEALAB: aero-hydro mechanics of a three-wings jumping vehicle (paper 000)'
VESSEL = 'sealab_three_wing'
SCENARIO = 'sealab_cruise'
SUSPENSIONS = ('suspension_front', 'suspension_rear')
SKID_CONTACTS = ('water_skid_front', 'water_skid_rear')
HYDROFOIL_POINT = 'hydrofoil_ac'

# A skid "loses contact" at a speed when it is out of the water (immersion <= 0, the contact
# force is zero) for more than this fraction of the run after the start-up ramp.
CONTACT_LOSS_THRESHOLD = 0.05
INTERNAL_DT = 1e-3              # s, the step the plant node uses
# Waves shorter than the skid (2.0 m x 0.4 m planing skid, vessel file) are averaged out over
# its wetted length, which a point probe does not do: the sea is cut at that wavelength,
# omega_max = sqrt(2 pi g / L_skid) = 5.55 rad/s, in the runs and in the linear estimate alike.
SKID_LENGTH = 2.0               # m
WAVE_GRID_DT = 0.01             # s, encounter grid: Nyquist pi / dt above omega_e(omega_max)
SETTLE_TIME = 5.0               # s after the ramp before statistics are taken

# Root-locus ranges: stiffness around the file's 50 kN/m, damping over the sea-hook damper's
# semi-active range (damping_min..damping_max in the file), speeds where the hull is lifted
# (the keel strips dry at equilibrium, only the skids wet: the paper's permanent-contact model).
STIFFNESS_RANGE = (10e3, 500e3)     # N/m
SPEED_RANGE = (12.5, 60.0)          # m/s


def _source():
    return f'fidelity {PAPER}'


# --------------------------------------------------------------------------- linear model
def paper_matrices(spec, speed, printed=False):
    """``(H, G, labels)`` of the paper's equation (7) for the hull and its two skids.

    State ``x = [z, theta, z', theta', delta_1, delta_1', delta_2, delta_2']`` (the paper's
    ``z``, and ``z_si = [delta_i, delta_i']`` with the constant trim ``theta_0si`` and the zero
    entry of equation (3) left out, which would make H and G singular by construction).
    ``delta_i`` is the suspension stroke, hull mount minus skid: ``delta_i = z - x_i theta - w_i``
    with ``w_i`` the skid heave and ``x_i`` the mount's distance ahead of the hull's centre of
    gravity (REP 103: positive pitch lowers the bow). The paper writes ``q_si = z - z_si``; the
    lever ``x_i theta`` is kept here (``P_i`` below), without it the skids would not see pitch.

    Hull, equation (5) with equation (4)'s blocks (``C`` = identity)::

        (Q + T) z' + (R + U) z + S_1 z_s1 + S_2 z_s2 = 0
        Q = [[I, 0], [0, M]],  R = [[0, -I], [0, 0]],  S_i = [[0, 0], [k_i e_i, c_i e_i]]

    with ``M = diag(m, J)``, ``e_i = [1, -x_i]`` (a vertical force at ``x_i`` in heave and
    pitch) and ``T = [0; sum A_f]``, ``U = [0; sum B_f]`` from the foils, equation (2), in the
    quasi-steady limit of Theodorsen's theory (Theodorsen 1935, NACA Rep. 496, C(k) = 1; the
    form of Bisplinghoff et al. 1962): a foil at ``x_f`` with ``u_f = z - x_f theta`` and angle
    of attack ``alpha = -theta - u_f' / U`` reacts ``e_f (m_a u_f'' + (q S CLa / U) u_f' +
    q S CLa theta)``, ``q = rho U^2 / 2``, flat-plate apparent mass ``m_a = rho pi (c/2)^2 s``.

    Skid ``i``, equation (6), in the skid's own heave ``q_si = P_i z - z_si = [w_i, w_i']``::

        (Q_si + T_si)(P_i z' - z_si') + (R_si + U_si)(P_i z - z_si) - S'_i z_si = f_i
        Q_si = [[1, 0], [0, m_i]],  R_si = [[0, -1], [0, 0]],  U_si = [[0, 0], [k_w, c_w]]
        S'_i = [[0, 0], [k_i, c_i]],  T_si = 0 (no skid added mass in the file)

    with the wetted skid's ``k_w = k_0 + k_U2 U^2`` and ``c_w = c_0 + c_U U`` (the file's
    water_contact). ``printed=True`` returns equation (7) exactly as printed: zero blocks
    (1,2), (1,3) instead of ``S_1``, ``S_2`` (which equation (5) puts there) and ``-(R_si +
    U_si)`` without the ``- S'_i`` of equation (6) on the skid diagonal.
    """
    hull = spec.body(spec.cabin)
    elements = {e.name: e.params for e in spec.elements}
    mass = np.diag([hull.mass, hull.pitch_inertia])
    A_foils = np.zeros((2, 4))
    B_foils = np.zeros((2, 4))
    for foil in spec.elements_of('foil'):
        p = foil.params
        x_f = spec.points[p['point']].at[0] - hull.cg[0]
        e_f = np.array([1.0, -x_f])
        lift_per_alpha = 0.5 * p['density'] * speed ** 2 * p['area'] * p['lift_slope']
        lift_per_rate = 0.5 * p['density'] * speed * p['area'] * p['lift_slope']
        apparent_mass = p['density'] * math.pi * (p['chord'] / 2) ** 2 * p['area'] / p['chord']
        rate_row = np.array([0.0, 0.0, 1.0, -x_f])       # u_f' from z' (and u_f'' from z'')
        A_foils += apparent_mass * np.outer(e_f, rate_row)
        B_foils += np.outer(e_f, lift_per_rate * rate_row + lift_per_alpha * np.eye(4)[1])
    identity, zero = np.eye(2), np.zeros((2, 2))
    Q = np.block([[identity, zero], [zero, mass]])
    R = np.block([[zero, -identity], [zero, zero]])
    T = np.vstack([np.zeros((2, 4)), A_foils])
    U = np.vstack([np.zeros((2, 4)), B_foils])
    H = np.zeros((8, 8))
    G = np.zeros((8, 8))
    H[:4, :4] = Q + T
    G[:4, :4] = R + U
    labels = ['z', 'theta', "z'", "theta'"]
    for i, name in enumerate(SUSPENSIONS):
        sus = elements[name]
        x_i = spec.points[sus['upper']].at[0] - hull.cg[0]
        skid = spec.body(spec.points[sus['lower']].body)
        contact = next(elements[c] for c in SKID_CONTACTS
                       if spec.points[elements[c]['point']].body == skid.name)
        k_i, c_i = sus['stiffness'], sus['damping']
        k_w = contact['stiffness'] + contact['stiffness_per_speed_squared'] * speed ** 2
        c_w = contact['damping'] + contact['damping_per_speed'] * speed
        e_i = np.array([1.0, -x_i])
        S_hull = np.zeros((4, 2))
        S_hull[2:, 0] = k_i * e_i
        S_hull[2:, 1] = c_i * e_i
        P = np.array([[1.0, -x_i, 0.0, 0.0], [0.0, 0.0, 1.0, -x_i]])
        Q_s = np.diag([1.0, skid.mass])
        RU_s = np.array([[0.0, -1.0], [k_w, c_w]])
        S_skid = np.array([[0.0, 0.0], [k_i, c_i]])
        rows = slice(4 + 2 * i, 6 + 2 * i)
        H[rows, :4] = Q_s @ P
        H[rows, rows] = -Q_s
        G[rows, :4] = RU_s @ P
        G[rows, rows] = -RU_s if printed else -RU_s - S_skid
        if not printed:
            G[:4, rows] = S_hull
        labels += [f'delta_{i + 1}', f"delta_{i + 1}'"]
    return H, G, labels


def roots_from_g_inverse_h(H, G):
    """Roots ``lambda = -1 / mu`` of ``H x' + G x = 0`` from the eigenvalues mu of G^-1 H.

    ``x = v exp(lambda t)`` gives ``(lambda H + G) v = 0``, i.e. ``G^-1 H v = -v / lambda``:
    the paper's G^-1 H has the reciprocal spectrum of the state matrix, and a root is stable
    (Re lambda < 0) exactly when Re mu > 0.
    """
    mu = np.linalg.eigvals(np.linalg.solve(G, H))
    return -1.0 / mu


def model_roots(model):
    """Roots of the core model's state matrix (sealab_ros.core.linear_analysis uses the same)."""
    return np.linalg.eigvals(model.state_matrices()[0])


def root_mismatch(a, b):
    """Largest |a_j - b_pi(j)| / max(1, |b|) over the best one-to-one pairing of two spectra."""
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    if a.shape != b.shape:
        raise InputError(_source(), 'spectra', (a.shape, b.shape), 'must have the same size')
    cost = np.abs(a[:, None] - b[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    return float(np.max(cost[rows, cols] / np.maximum(1.0, np.abs(b[cols]))))


def suspension_overrides(stiffness=None, damping=None, hydrofoil_x=None, spec=None):
    """Vessel-file overrides for both suspensions (and the hydrofoil's position)."""
    out = {}
    for name in SUSPENSIONS:
        if stiffness is not None:
            out[f'elements.{name}.stiffness'] = float(stiffness)
        if damping is not None:
            out[f'elements.{name}.damping'] = float(damping)
    if hydrofoil_x is not None:
        at = list((spec or load_vessel(VESSEL)).points[HYDROFOIL_POINT].at)
        at[0] = float(hydrofoil_x)
        out[f'points.{HYDROFOIL_POINT}.at'] = at
    return out


def skids_only_wet(model):
    """True when the equilibrium has exactly the two skids wet (the paper's linear regime)."""
    wet = {n for n, a in zip(model.contact_names, model.con_active) if a}
    return wet == set(SKID_CONTACTS)


def root_locus(parameter, values, speed=None):
    """Roots (len(values), 2n) of the core model as one parameter varies.

    ``parameter``: 'stiffness' or 'damping' (both suspensions together) or 'speed'.
    """
    spec = load_vessel(VESSEL)
    speed = spec.speed if speed is None else speed
    out = []
    for value in values:
        if parameter == 'speed':
            model = build_model(VESSEL, speed=value)
        elif parameter in ('stiffness', 'damping'):
            model = build_model(VESSEL, speed=speed,
                                overrides=suspension_overrides(**{parameter: value}))
        else:
            raise InputError(_source(), 'parameter', parameter,
                             "must be 'stiffness', 'damping' or 'speed'")
        out.append(np.sort_complex(model_roots(model)))
    return np.array(out)


def printed_roots(spec, speed):
    """Roots of equation (7) as printed: ``lambda`` of ``G v = -lambda H v`` (G is singular)."""
    H, G, _ = paper_matrices(spec, speed, printed=True)
    return scipy.linalg.eigvals(G, -H)


def with_hydrofoil_at(spec, hydrofoil_x):
    """The vessel spec with the hydrofoil's aerodynamic centre moved to x = ``hydrofoil_x``."""
    point = spec.points[HYDROFOIL_POINT]
    points = dict(spec.points)
    points[HYDROFOIL_POINT] = dataclasses.replace(point, at=(float(hydrofoil_x),) + point.at[1:])
    return dataclasses.replace(spec, points=points)


def max_growth_rate(hydrofoil_x, speed, spec=None):
    """Largest Re(lambda) (1/s) of the paper's assembly with the hydrofoil at ``hydrofoil_x``.

    The paper's linear model (skids permanently wet). The core model is not used for this
    scan: moving the hydrofoil ahead shifts its trim lift, and from about 0.3 m ahead of the
    cg its static equilibrium has the front skid out of the water (a nonlinear boundary that
    the linear model does not have).
    """
    spec = with_hydrofoil_at(spec or load_vessel(VESSEL), hydrofoil_x)
    H, G, _ = paper_matrices(spec, speed)
    return float(roots_from_g_inverse_h(H, G).real.max())


def paper_stiffness_determinant(hydrofoil_x, speed, spec=None):
    """det G of the paper's assembly with the hydrofoil at ``hydrofoil_x``: zero at divergence.

    A root crossing zero (static divergence) makes ``G v = 0`` solvable (lambda = 0 in
    ``(lambda H + G) v = 0``), so the boundary is where det G changes sign. Normalised by its
    value with the hydrofoil at the file's position so that the scale is O(1).
    """
    spec = spec or load_vessel(VESSEL)
    return (np.linalg.det(paper_matrices(with_hydrofoil_at(spec, hydrofoil_x), speed)[1])
            / np.linalg.det(paper_matrices(spec, speed)[1]))


def divergence_position(speed, bracket=(-0.3, 5.0), criterion=max_growth_rate, spec=None):
    """Hydrofoil x (m ahead of the hull's cg) where the linear craft diverges, by brentq.

    The hydrofoil carries most of the weight; ahead of a neutral point its lift-curve slope
    destabilises pitch faster than the skids and the aerofoil restore it. ``criterion`` is
    :func:`max_growth_rate` (a root crossing Re = 0) or :func:`paper_stiffness_determinant`
    (det G = 0); they agree when the crossing is a real root (static divergence, not flutter).
    Returns None if the bracket holds no sign change.
    """
    spec = spec or load_vessel(VESSEL)
    lo, hi = bracket
    if criterion(lo, speed, spec) * criterion(hi, speed, spec) > 0:
        return None
    return scipy.optimize.brentq(criterion, lo, hi, args=(speed, spec), xtol=1e-9)


# --------------------------------------------------------------------------- time domain
def sea_spec(seed=None):
    """The 10 kn JONSWAP wind sea of the ``sealab_cruise`` scenario (its seed unless given)."""
    scenario = load_scenario(SCENARIO)
    return dict(scenario.sea), int(scenario.seed if seed is None else seed), scenario.ramp_time


def shortest_wave_omega(gravity=waves.G):
    """Wave frequency (rad/s) of a deep-water wave as long as the skid, sqrt(2 pi g / L)."""
    return math.sqrt(2.0 * math.pi * gravity / SKID_LENGTH)


def sea_components(speed, duration, seed=None):
    """Seeded components of the scenario's sea, cut at :func:`shortest_wave_omega`.

    ``waves.random_sea`` on the encounter grid of ``speed`` (0 for an earth-frame record);
    same seed, same phases. Returns (components, wind sea).
    """
    spec, seed, _ = sea_spec(seed)
    sea = waves.jonswap_from_wind(waves.knots_to_mps(spec['wind_speed_kn']), spec.get('fetch'))
    omega_max = shortest_wave_omega()
    heading = math.radians(spec.get('heading_deg', 180.0))
    nyquist = math.pi / WAVE_GRID_DT
    if abs(waves.encounter_frequency(omega_max, speed, heading)) > nyquist:
        raise InputError(_source(), 'speed', speed,
                         f'must keep the encounter frequency of the shortest wave below the '
                         f'grid Nyquist {nyquist:.0f} rad/s')

    def spectrum(omega):
        return np.where(np.asarray(omega) <= omega_max, sea.spectrum(omega), 0.0)
    return waves.random_sea(spectrum, seed, duration, WAVE_GRID_DT, speed=speed,
                            heading=heading), sea


def constant_speed_run(speed, duration, seed=None, dt=INTERNAL_DT):
    """One run at a constant forward speed in the scenario's sea; returns (model, result, t0).

    ``t0`` is the time from which statistics are taken (after the ramp and a settling time).
    """
    speed = float(speed)
    if not (math.isfinite(speed) and speed > 0.0):
        raise InputError(_source(), 'speed', speed, 'must be a finite number > 0 (m/s)')
    ramp_time = sea_spec()[2]
    model = build_model(VESSEL, speed=speed)
    components, _ = sea_components(speed, duration, seed)
    # Constant speed: the components sit on the FFT grid of the run, synthesis is exact.
    field = waves.synthesize(components, model.probe_xy[:, 0], model.probe_xy[:, 1], duration,
                             dt, speed=speed)
    t = field.t
    ramp = np.clip(t / ramp_time, 0.0, 1.0)[:, None]
    result = simulate(model, t, field.elevation * ramp, field.elevation_rate * ramp,
                      output_every=10)
    return model, result, ramp_time + SETTLE_TIME


def contact_statistics(model, result, t0):
    """Contact and motion statistics of a run after ``t0``.

    ``dry_fraction``: per skid, the fraction of samples with the skid out of the water
    (``contact_wet`` False: immersion <= 0). ``both_dry``: both at once (the hull flying on its
    foils between crests). ``pitch_rms`` (deg) and ``heave_rms`` (m) about equilibrium.
    """
    keep = result.t >= t0
    columns = [model.contact_names.index(c) for c in SKID_CONTACTS]
    wet = result.contact_wet[keep][:, columns]
    return {
        'dry_fraction': (1.0 - wet.mean(axis=0)).tolist(),
        'both_dry': float(np.mean(~wet.any(axis=1))),
        'pitch_rms': float(np.degrees(result.dof('hull.pitch')[keep].std())),
        'heave_rms': float(result.dof('hull.heave')[keep].std()),
        'stroke_rms': result.stroke[keep].std(axis=0).tolist(),
    }


def contact_loss_fraction(stats):
    """The contact-loss fraction of a run: the larger of the two skids' dry fractions."""
    return max(stats['dry_fraction'])


def speed_sweep(speeds, duration, seed=None):
    """Statistics (list of dicts, one per speed) of constant-speed runs."""
    out = []
    for speed in speeds:
        stats = contact_statistics(*constant_speed_run(speed, duration, seed))
        out.append(dict(stats, speed=float(speed), loss=contact_loss_fraction(stats)))
    return out


def critical_speed(sweep, duration, seed=None, threshold=CONTACT_LOSS_THRESHOLD, xtol=0.05):
    """Lowest speed where the skids start to lose contact, by brentq.

    Definition: at a constant speed U, in the scenario's sea (seed, ``duration``), a skid is out
    of the water at an instant when its immersion is <= 0 (no contact force); the run's
    contact-loss fraction is the larger of the two skids' fractions of time out of the water
    after the ramp and settling time (:func:`contact_loss_fraction`); the critical speed is the
    U where that fraction crosses ``threshold`` (5 %). The sweep brackets the first crossing;
    brentq then runs the simulation itself (same seed, same duration) inside that bracket.
    Returns None if the sweep never crosses (or is above it from its first speed).
    """
    loss = np.array([s['loss'] for s in sweep]) - threshold
    above = np.nonzero(loss > 0.0)[0]
    if not len(above) or above[0] == 0:
        return None
    lo, hi = sweep[above[0] - 1]['speed'], sweep[above[0]]['speed']

    def excess(speed):
        stats = contact_statistics(*constant_speed_run(speed, duration, seed))
        return contact_loss_fraction(stats) - threshold
    return scipy.optimize.brentq(excess, lo, hi, xtol=xtol)


def pitch_peak_speed(sweep):
    """Speed of the largest pitch RMS in the sweep: a parabola through the grid maximum and its
    neighbours (np.polyfit), or the grid point itself at an end of the sweep."""
    pitch = np.array([s['pitch_rms'] for s in sweep])
    speeds = np.array([s['speed'] for s in sweep])
    i = int(np.argmax(pitch))
    if i == 0 or i == len(sweep) - 1:
        return float(speeds[i]), float(pitch[i])
    a, b, c = np.polyfit(speeds[i - 1:i + 2], pitch[i - 1:i + 2], 2)
    peak = -b / (2 * a)
    return float(peak), float(np.polyval([a, b, c], peak))


def relative_motion_rao(model, wave_omega):
    """Complex RAO (len(wave_omega), n_skids) of each skid's rise out of the water, per metre
    of wave amplitude, in the scenario's head seas: ``s = G_c q + H_c u`` (the contact's
    stroke, skid heave minus sea elevation at its probe), dofs from
    :func:`sealab_ros.core.linear_analysis.regular_wave_rao`."""
    wave_omega = np.asarray(wave_omega, float)
    rao, _ = linear_analysis.regular_wave_rao(model, wave_omega, heading=math.pi,
                                              gravity=model.gravity)
    k = wave_omega ** 2 / model.gravity
    # Head seas: the probe at x sees exp(i k x) (regular_wave_rao's phase at heading pi).
    inputs = np.zeros((len(wave_omega), model.n_inputs), complex)
    inputs[:, :model.n_probes] = np.exp(1j * np.outer(k, model.probe_xy[:, 0]))
    columns = [model.contact_names.index(c) for c in SKID_CONTACTS]
    G, H = model.con_G[columns], model.con_H[columns]
    return rao @ G.T + inputs @ H.T


def linear_dry_fraction(speed, n_omega=1500):
    """Linear (Gaussian) estimate of each skid's dry fraction at a constant speed.

    The linear model (every wet contact kept wet) in the scenario's sea gives the relative
    motion ``s`` of each skid as a zero-mean Gaussian process of variance
    ``sigma^2 = integral |RAO_s(w)|^2 S(w) dw`` (superposition of the linear responses to
    the sea's components, St. Denis & Pierson 1953), integrated up to
    :func:`shortest_wave_omega` as the runs are; the skid is out of the water when ``s``
    exceeds its static immersion ``d``, so the fraction of time dry is ``P(s > d) =
    Q(d / sigma)`` (Gaussian tail, ``scipy.stats.norm.sf``). Returns (fractions, sigmas,
    immersions).
    """
    spec, _, _ = sea_spec()
    sea = waves.jonswap_from_wind(waves.knots_to_mps(spec['wind_speed_kn']), spec.get('fetch'))
    model = build_model(VESSEL, speed=speed)
    # Below 0.2 rad/s the 10 kn sea holds no energy (S < 1e-30 m^2 s).
    omega = np.linspace(0.2, shortest_wave_omega(model.gravity), n_omega)
    rao = relative_motion_rao(model, omega)
    sigma = np.sqrt(np.trapezoid(np.abs(rao) ** 2 * sea.spectrum(omega)[:, None], omega, axis=0))
    immersion = model.con_immersion[[model.contact_names.index(c) for c in SKID_CONTACTS]]
    return scipy.stats.norm.sf(immersion / sigma), sigma, immersion


def linear_critical_speed(bracket=(1.0, 30.0), threshold=CONTACT_LOSS_THRESHOLD):
    """Speed where the linear estimate of the larger dry fraction crosses ``threshold``."""
    return scipy.optimize.brentq(lambda u: linear_dry_fraction(u)[0].max() - threshold,
                                 *bracket, xtol=1e-4)


def acceleration_profile(t, start_speed, final_speed, acceleration, hold_time):
    """Forward speed (m/s) of the acceleration run: constant ``acceleration`` then held."""
    return np.minimum(start_speed + acceleration * np.maximum(t - hold_time, 0.0), final_speed)


def acceleration_run(duration, start_speed=10.0, final_speed=50.0, acceleration=1.0,
                     hold_time=5.0, seed=None, wave_record=600.0, dt=INTERNAL_DT):
    """The acceleration run of Figs. 3-5: speed programme in the scenario's sea.

    The model is built (static equilibrium) at ``start_speed``; the speed-dependent foil and
    skid terms follow the instantaneous speed (``simulate(..., speed=...)``). The sea is
    synthesised in the earth frame (wave-frequency grid of a ``wave_record`` s record at zero
    speed) and evaluated at the hull's track ``X0(t) = integral U dt``, so the encounter
    frequency follows the speed too.
    """
    ramp_time = sea_spec()[2]
    model = build_model(VESSEL, speed=start_speed)
    components, _ = sea_components(0.0, wave_record, seed)
    t = np.arange(0.0, duration, dt)
    speed = acceleration_profile(t, start_speed, final_speed, acceleration, hold_time)
    track = scipy.integrate.cumulative_trapezoid(speed, t, initial=0.0)
    field = waves.evaluate(components, t, model.probe_xy[:, 0], model.probe_xy[:, 1],
                           vessel_x=track, vessel_speed=speed)
    ramp = np.clip(t / ramp_time, 0.0, 1.0)[:, None]
    result = simulate(model, t, field.elevation * ramp, field.elevation_rate * ramp,
                      speed=speed, output_every=10)
    return model, result, speed[::10]


# --------------------------------------------------------------------------- the paper's run
# Full run: finer sweep, longer records and a second sea realisation for the critical speed;
# quick run (what the tests use): coarser and shorter, same definitions.
FULL = {'sweep_speeds': (2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 14.0, 16.0, 20.0, 25.0, 30.0, 40.0,
                         50.0),
        'duration': 120.0, 'seeds': (None, 11), 'brentq_xtol': 0.05, 'locus_points': 25,
        'acceleration': 1.0, 'run_duration': 55.0}
QUICK = {'sweep_speeds': (4.0, 8.0, 12.0, 16.0, 25.0, 50.0),
         'duration': 30.0, 'seeds': (None,), 'brentq_xtol': 0.25, 'locus_points': 9,
         'acceleration': 2.0, 'run_duration': 30.0}
EIGEN_SPEEDS = (12.5, 25.0, 50.0)
BOUNDARY_SPEEDS = np.linspace(10.0, 60.0, 11)


def _plot_root_loci(out_dir, loci, printed, reference_roots):
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 5))
    for ax, (name, (values, roots, unit, scale)) in zip(axes, loci.items()):
        points = ax.scatter(roots.real.ravel(), roots.imag.ravel(),
                            c=np.repeat(values / scale, roots.shape[1]), s=10, cmap='viridis')
        ax.plot(reference_roots.real, reference_roots.imag, 'rx', ms=9, label='vessel file')
        if name == 'stiffness':
            ax.plot(printed.real, printed.imag, 'ks', mfc='none', ms=9,
                    label='eq. (7) as printed\n(same for every k)')
        fig.colorbar(points, ax=ax, label=f'{name} ({unit})')
        ax.axvline(0.0, color='grey', lw=0.8)
        ax.set_xlabel('Re lambda (1/s)')
        ax.set_ylabel('Im lambda (rad/s)')
        ax.set_title(f'roots of H x\' + G x = 0 against suspension {name}'
                     if name != 'speed' else 'roots against forward speed')
        ax.legend(fontsize=8, loc='upper left')
    return save_figure(fig, Path(out_dir) / 'sealab_root_loci.png')


def _plot_boundary(out_dir, speeds, boundary, file_x):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.plot(speeds, boundary, 'o-', label='divergence (brentq on max Re lambda)')
    ax.axhline(file_x, color='r', ls='--', label=f'hydrofoil in the file ({file_x:+.2f} m)')
    ax.fill_between(speeds, boundary, np.nanmax(boundary) * 1.1, color='r', alpha=0.1,
                    label='unstable (linear model, skids wet)')
    ax.set_xlabel('forward speed (m/s)')
    ax.set_ylabel('hydrofoil x ahead of the cg (m)')
    ax.set_title('Stability boundary of the three-wing linear model')
    ax.legend(fontsize=8, loc='upper right')
    return save_figure(fig, Path(out_dir) / 'sealab_stability_boundary.png')


def _plot_sweep(out_dir, sweeps, critical, peak):
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for label, sweep in sweeps.items():
        speeds = [s['speed'] for s in sweep]
        for i, name in enumerate(SKID_CONTACTS):
            ax.plot(speeds, [s['dry_fraction'][i] for s in sweep], 'o-' if i == 0 else 's--',
                    label=f'{name} dry, {label}')
        ax.plot(speeds, [s['both_dry'] for s in sweep], 'k:', label=f'both dry, {label}')
        bx.plot(speeds, [s['pitch_rms'] for s in sweep], 'o-', label=f'pitch RMS, {label}')
    ax.axhline(CONTACT_LOSS_THRESHOLD, color='r', lw=0.8, label='threshold')
    for label, speed in critical.items():
        if speed is not None:
            ax.axvline(speed, color='r', ls='--')
            ax.annotate(f'{label}: {speed:.2f} m/s', (speed, 0.45 + 0.15 * len(ax.texts)),
                        rotation=90, fontsize=7)
    bx.axvline(peak[0], color='k', ls='--', lw=0.8)
    ax.set_ylabel('fraction of time out of the water')
    ax.set_title('Skid contact loss in the 10 kn JONSWAP sea (constant-speed runs)')
    ax.legend(fontsize=7)
    bx.set_xlabel('forward speed (m/s)')
    bx.set_ylabel('hull pitch RMS (deg)')
    bx.legend(fontsize=7)
    return save_figure(fig, Path(out_dir) / 'sealab_contact_loss.png')


def _plot_acceleration(out_dir, model, result, speed):
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    axes[0].plot(result.t, speed)
    axes[0].set_ylabel('speed (m/s)')
    axes[0].set_title('Acceleration run in the 10 kn JONSWAP sea (paper Figs. 3-5)')
    axes[1].plot(result.t, np.degrees(result.dof('hull.pitch')))
    axes[1].set_ylabel('pitch (deg, + bow down)')
    for i, name in enumerate(SUSPENSIONS):
        axes[2].plot(result.t, result.stroke[:, i], lw=0.8, label=name)
    axes[2].axhline(model.sus_lower_limit[0], color='k', lw=0.6, ls='--')
    axes[2].axhline(model.sus_upper_limit[0], color='k', lw=0.6, ls='--')
    axes[2].set_ylabel('skid stroke (m, + extends)')
    axes[2].legend(fontsize=8)
    for i, name in enumerate(SKID_CONTACTS):
        column = model.contact_names.index(name)
        axes[3].plot(result.t, result.contact_wet[:, column] + 1.5 * i, lw=0.6, label=name)
    axes[3].set_ylabel('wet 1 / dry 0 (rear + 1.5)')
    axes[3].set_xlabel('t (s)')
    axes[3].legend(fontsize=8)
    return save_figure(fig, Path(out_dir) / 'sealab_acceleration.png')


def _segment(result, speed, lo, hi):
    """Samples of the acceleration run with lo <= speed < hi after the start-up ramp."""
    return (speed >= lo) & (speed < hi) & (result.t >= SETTLE_TIME)


def run(out_dir, quick=False):
    """Everything above for paper 000; PNGs into out_dir. Returns the PaperResult."""
    settings = QUICK if quick else FULL
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    spec = load_vessel(VESSEL)
    rows, goals, figures = [], [], []
    section = 'section 4, eq. (7)'

    # 1. Linear model: the paper's G^-1 H against the core model's state matrix.
    mismatches = []
    for speed in EIGEN_SPEEDS:
        model = build_model(VESSEL, speed=speed)
        H, G, _ = paper_matrices(spec, speed)
        mismatches.append((speed, skids_only_wet(model),
                           root_mismatch(roots_from_g_inverse_h(H, G), model_roots(model))))
    worst = max(m for _, _, m in mismatches)
    rows.append(Comparison(section, f'U = {", ".join(f"{s:g}" for s in EIGEN_SPEEDS)} m/s',
                           'roots -1/eig(G^-1 H) of the paper assembly vs core state matrix',
                           'relative', None, worst, 'check',
                           'independent assembly from the file parameters; best pairing'))
    goals.append(Goal('paper G^-1 H spectrum equals the core model spectrum', worst < 1e-9,
                      f'largest relative root difference {worst:.2e} at '
                      f'{", ".join(f"{s:g}" for s in EIGEN_SPEEDS)} m/s (skids-only wet: '
                      f'{all(w for _, w, _ in mismatches)})'))

    model = build_model(VESSEL)
    for mode in linear_analysis.modes(model):
        kind = 'pair' if abs(mode.eigenvalue.imag) > 1e-9 else 'real root'
        case = f'U = {model.reference_speed:g} m/s, {kind}, {mode.dominant_dof}'
        rows.append(Comparison(section, case, 'natural frequency |lambda|/2 pi', 'Hz', None,
                               mode.natural_frequency_hz, 'derived',
                               f'lambda = {mode.eigenvalue.real:.3f}'
                               f'{mode.eigenvalue.imag:+.3f}j 1/s'))
        if kind == 'pair':
            rows.append(Comparison(section, case, 'damping ratio', '-', None,
                                   mode.damping_ratio, 'derived', ''))

    H_p, G_p, _ = paper_matrices(spec, model.reference_speed, printed=True)
    rank = int(np.linalg.matrix_rank(G_p))
    rows.append(Comparison(section, 'eq. (7) as printed, U = 25 m/s', 'rank of G (8 states)',
                           '-', None, rank, 'check',
                           'G^-1 needs rank 8: the foils of eq. (2) give no heave stiffness '
                           'and the printed (1,2), (1,3) blocks drop the suspensions S_i'))

    # Root loci over suspension stiffness, damping and speed.
    n_points = settings['locus_points']
    stiffness = np.geomspace(*STIFFNESS_RANGE, n_points)
    damping = np.linspace(model.sus_c_min.min(), model.sus_c_max.max(), n_points)
    speeds = np.linspace(*SPEED_RANGE, n_points)
    loci = {'stiffness': (stiffness, root_locus('stiffness', stiffness), 'kN/m', 1e3),
            'damping': (damping, root_locus('damping', damping), 'kN s/m', 1e3),
            'speed': (speeds, root_locus('speed', speeds), 'm/s', 1.0)}
    printed_by_k = [np.sort_complex(printed_roots(load_vessel(
        VESSEL, overrides=suspension_overrides(stiffness=k)), model.reference_speed))
        for k in stiffness]
    printed_spread = float(np.max(np.abs(np.array(printed_by_k) - printed_by_k[0])))
    consistent_spread = float(np.max(np.abs(loci['stiffness'][1] - loci['stiffness'][1][0])))
    rows.append(Comparison(section, f'k = {STIFFNESS_RANGE[0] / 1e3:g}..'
                           f'{STIFFNESS_RANGE[1] / 1e3:g} kN/m, U = 25 m/s',
                           'largest root movement, eq. (7) as printed', '1/s', None,
                           printed_spread, 'check',
                           f'with S_i restored (eqs. (5), (6)) the roots move by '
                           f'{consistent_spread:.1f} 1/s: the printed form has no root locus '
                           'in the suspension parameters'))
    lifted = all(skids_only_wet(build_model(VESSEL, speed=s)) for s in speeds)
    for name, (values, roots, unit, scale) in loci.items():
        regime = '' if name != 'speed' else (', skids-only wet at every speed' if lifted else
                                             ', NOT skids-only wet at every speed')
        rows.append(Comparison(section, f'{name} {values[0] / scale:g}..{values[-1] / scale:g}'
                               f' {unit}', 'largest Re lambda on the root locus', '1/s', None,
                               float(roots.real.max()), 'derived',
                               ('stable throughout' if roots.real.max() < 0 else 'UNSTABLE')
                               + regime))
    figures.append(_plot_root_loci(out_dir, loci, printed_roots(spec, model.reference_speed),
                                   model_roots(model)))

    # Stability boundary: hydrofoil position of divergence against speed.
    file_x = spec.points[HYDROFOIL_POINT].at[0] - spec.body(spec.cabin).cg[0]
    boundary = np.array([divergence_position(s, spec=spec) or np.nan for s in BOUNDARY_SPEEDS])
    for speed in EIGEN_SPEEDS:
        by_roots = divergence_position(speed, spec=spec)
        by_det = divergence_position(speed, criterion=paper_stiffness_determinant, spec=spec)
        rows.append(Comparison(section, f'U = {speed:g} m/s',
                               'hydrofoil x at divergence (ahead of cg)', 'm', None, by_roots,
                               'derived', f'det G = 0 gives {by_det:.6f} m (static '
                               f'divergence); file has {file_x:+.2f} m'))
    figures.append(_plot_boundary(out_dir, BOUNDARY_SPEEDS, boundary, file_x))

    # 2. Intermittent contact: speed sweep and critical speed per sea realisation.
    sweeps, critical = {}, {}
    for seed in settings['seeds']:
        label = f'seed {sea_spec(seed)[1]}'
        sweep = speed_sweep(settings['sweep_speeds'], settings['duration'], seed)
        sweeps[label] = sweep
        critical[label] = critical_speed(sweep, settings['duration'], seed,
                                         xtol=settings['brentq_xtol'])
    first = next(iter(sweeps))
    sweep = sweeps[first]
    losses = [s['loss'] for s in sweep]
    monotone = all(b >= a for a, b in zip(losses, losses[1:]))
    goals.append(Goal('contact loss grows with speed (sweep)', monotone,
                      ', '.join(f'{s["speed"]:g}: {s["loss"]:.3f}' for s in sweep)))
    for label, speed in critical.items():
        rows.append(Comparison('section 4, intermittent contact',
                               f'10 kn JONSWAP, {label}, {settings["duration"]:g} s runs',
                               f'critical speed (a skid dry > {CONTACT_LOSS_THRESHOLD:.0%} '
                               'of the time)', 'm/s', None,
                               math.nan if speed is None else speed, 'derived',
                               'brentq on the simulation, bracketed by the sweep'))
    found = all(v is not None for v in critical.values())
    goals.append(Goal('critical speed found by the sweep', found,
                      ', '.join(f'{k}: {v if v is None else round(v, 3)} m/s'
                                for k, v in critical.items())))
    linear_speed = linear_critical_speed()
    below_jump, above_jump = (float(linear_dry_fraction(linear_speed + d)[0].max())
                              for d in (-0.01, 0.01))
    rows.append(Comparison('section 4, intermittent contact', '10 kn JONSWAP, linear model',
                           'critical speed, Gaussian estimate Q(d / sigma) = '
                           f'{CONTACT_LOSS_THRESHOLD:g}', 'm/s', None, linear_speed, 'derived',
                           f'time domain {first}: {critical[first] or math.nan:.2f} m/s. A '
                           f'jump, {below_jump:.4f} -> {above_jump:.4f}: there the static trim '
                           'lifts the last hull strip out of the water'))
    cruise = min(sweep, key=lambda s: abs(s['speed'] - spec.speed))
    linear_cruise = float(linear_dry_fraction(cruise['speed'])[0].max())
    rows.append(Comparison('section 4, intermittent contact', f'U = {cruise["speed"]:g} m/s',
                           'skid dry fraction, linear Gaussian estimate', '-', None,
                           linear_cruise, 'derived', f'time domain {cruise["loss"]:.3f}'))
    rows.append(Comparison('section 4, intermittent contact',
                           f'U = {cruise["speed"]:g} m/s ({first})', 'skid dry fraction '
                           '(front, rear larger)', '-', None, cruise['loss'], 'derived',
                           f'both dry {cruise["both_dry"]:.3f}: the permanent-contact linear '
                           'model does not hold at the file\'s cruise speed'))
    peak_speed, peak_pitch = pitch_peak_speed(sweep)
    top = sweep[-1]
    rows.append(Comparison('section 4, "jumping from crest to crest"', first,
                           'speed of the largest pitch RMS', 'm/s', None, peak_speed,
                           'derived', f'{peak_pitch:.2f} deg RMS there; onset of contact loss '
                           f'{critical[first] or math.nan:.2f} m/s'))
    rows.append(Comparison('section 4, "jumping from crest to crest"', first,
                           f'pitch RMS at {top["speed"]:g} m/s / at the peak', '-', None,
                           top['pitch_rms'] / peak_pitch, 'check',
                           '< 1: the paper\'s "smaller fluctuations in the pitch motion" above '
                           'the critical speed'))
    figures.append(_plot_sweep(out_dir, sweeps, critical, (peak_speed, peak_pitch)))

    # 3. Acceleration run to 50 m/s.
    model, result, speed = acceleration_run(settings['run_duration'],
                                            acceleration=settings['acceleration'])
    figures.append(_plot_acceleration(out_dir, model, result, speed))
    case = (f'10 -> 50 m/s at {settings["acceleration"]:g} m/s^2, 10 kn JONSWAP')
    for i, name in enumerate(SUSPENSIONS):
        rows.append(Comparison('Fig. 5', case, f'{name} stroke range (min)', 'm', None,
                               float(result.stroke[:, i].min()), 'derived',
                               f'max {result.stroke[:, i].max():+.3f} m, '
                               f'{int(result.end_stop_hits[i])} end-stop hits'))
    for lo, hi in ((10.0, 20.0), (40.0, 50.01)):
        keep = _segment(result, speed, lo, hi)
        rows.append(Comparison('Fig. 4', f'{case}, {lo:g}..{min(hi, 50):g} m/s',
                               'pitch RMS', 'deg', None,
                               float(np.degrees(result.dof('hull.pitch')[keep].std())),
                               'derived', ''))
    keep = _segment(result, speed, 49.99, 50.01)
    columns = [model.contact_names.index(c) for c in SKID_CONTACTS]
    rows.append(Comparison('Fig. 5', f'{case}, at 50 m/s', 'skid dry fraction (larger)', '-',
                           None, float(1.0 - result.contact_wet[keep][:, columns].mean(axis=0)
                                       .min()), 'derived', ''))
    goals.append(Goal('acceleration run reaches 50 m/s', bool(speed.max() >= 50.0 - 1e-9)
                      and bool(np.all(np.isfinite(result.q))),
                      f'{speed.max():.1f} m/s reached at t = '
                      f'{result.t[np.argmax(speed >= 50.0 - 1e-9)]:.1f} s, '
                      f'solver {result.solver}'))
    elapsed = time.monotonic() - started
    return PaperResult(paper=PAPER, title=TITLE, comparisons=rows, goals=goals,
                       figures=[str(f) for f in figures], notes=_notes(quick, elapsed))


def _notes(quick, elapsed):
    spec = sea_spec()[0]
    sea = waves.jonswap_from_wind(waves.knots_to_mps(spec['wind_speed_kn']), spec.get('fetch'))
    return (f"""
The paper gives the model (equations (1)-(7)) and qualitative statements, but no parameter,
eigenvalue or critical speed, so every row is `derived` (our number, the paper has none) or a
`check` of the paper's own equations. Parameters: `config/vessels/sealab_three_wing.yaml`
(design estimates documented in the file), sea: `config/scenarios/sealab_cruise.yaml` (10 kn
wind; with no fetch in the paper the sea is fully developed, so `jonswap_from_wind` gives the
Pierson-Moskowitz limit, gamma {sea.gamma:g}, Hs {sea.hs:.2f} m, Tp {sea.tp:.2f} s).

- Linear model: `paper_matrices` assembles H and G of equation (7) from the file's numbers
  (foils quasi-steady, Theodorsen C(k) = 1); the roots are `-1/eig(G^-1 H)`.
- Sea cut at waves as long as the skid ({SKID_LENGTH:g} m, omega <= {shortest_wave_omega():.2f}
  rad/s) in the runs and in the linear estimate alike; exact FFT synthesis at constant speed.
- Contact loss: a skid is out of the water when its immersion is <= 0; a speed loses contact
  when either skid is out for more than {CONTACT_LOSS_THRESHOLD:.0%} of the run after the
  {SETTLE_TIME:g} s settling time following the start-up ramp.
- {'Quick' if quick else 'Full'} run, {elapsed:.0f} s.
""")
