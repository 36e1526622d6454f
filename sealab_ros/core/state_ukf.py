"""Unscented Kalman filter of a vessel's state, for vessels whose contacts leave the water.

Where the skids of a craft lift off (sealab_three_wing at cruise), the generalised contact force
is not linear in the state: a wet contact pushes with ``k i - c i'`` on its immersion ``i``, a
dry one not at all, and the immersion depends on the sea elevation at the contact, not only on
the generalised sea force the linear :class:`~sealab_ros.core.state_filter.StateFilter` keeps.
This filter's process model is the core model's own right-hand side::

    M q'' = E_u u + E_v u' - K q - C q' + Q_nl(q, q', u, u', c) + e

with ``Q_nl`` computed by :class:`sealab_ros.core.integrators.NonlinearForces` (the object the
plant's integrator uses: lift-off, end stops, the commanded damping ``c``), integrated over the
filter step by the plant's own scheme (ETD2RK on sub-steps of at most MAX_SUBSTEP: the linear
part exact by ``expm``, the nonlinear force linear over each sub-step; Cox & Matthews 2002).
The sea enters as the elevation ``u`` (and ``u'``) at each probe, each a second-order
resonator driven by coloured noise (Fossen 2011, sec. 8.2.5), fitted to the scenario's sea
record (:func:`probe_sea_model`)::

    u'' = -w0^2 u - 2 zeta w0 u' + eta,    eta' = -wc eta + sqrt(2 wc) s_eta w   (per probe)

The drift force ``e``, the IMU biases and the IMU scale-factor and misalignment terms ``T``
are the linear filter's (``state_filter``), the scale factors as Schmidt consider states
(``sensor_error_update``; the unscented update with their gain rows at zero), the drift force
at UKF_DRIFT_FRACTION of the sea force. Each IMU channel reads through its anti-alias filter
as states (``StateFilter._build_antialias``): ``y = C s + D v``, ``s' = A s + B v`` per
sample, with ``v`` the sensing element's output, ``(I + T)`` times the specific force
(the linear rows ``r x`` plus the nonlinear acceleration ``M^-1 Q_nl``) plus bias, clipped
to the full scale as the IMU model clips it, and the output clipped again as its register
is. The sensor's white noise goes through the same states (ANTIALIAS_NOISE), coloured as the
IMU puts it out; R keeps its direct part. So does the sea's rate roughness on a wet contact
(``probe_roughness``, :func:`probe_sea_model`): the plant feels the elevation rate at every
internal step, the filter one rate per step, and an accelerometer samples the contact's
damping force at an instant (sealab_cruise: 2.7 m/s of roughness through 1000 N s/m on an
80 kg skid, 34 m/s^2 at the element); it is noise of the element in proportion to the sigma
points in which the contact is wet (:meth:`UnscentedStateFilter.roughness_variance`), not a
motion the filter should follow. The linear filter's moment expansion of the
anti-alias filter assumes motion smooth over its delay; a skid's slam is not
(``antialias_states=False`` gives the expansion back).
Strokes are the linear filter's rows.

The filter is ``filterpy.kalman.UnscentedKalmanFilter`` with ``MerweScaledSigmaPoints``
(alpha UKF_ALPHA, beta 2, kappa UKF_KAPPA; Wan & van der Merwe 2000). filterpy calls ``fx``
and ``hx`` once per sigma point; here the sigma points are propagated through the core model
all at once (NonlinearForces is vectorised over a leading axis, :class:`BatchUnscented
KalmanFilter`) and the readings of all points computed at once for the update
(:meth:`UnscentedStateFilter._update`, filterpy's unscented transform). With
``transform='contact'`` neither step uses those sigma points: the Gaussian is carried
through the process model and the readings by :mod:`~sealab_ros.core.contact_transform`,
quadrature in the subspace the nonlinear forces read (:meth:`UnscentedStateFilter.
nonlinear_subspace`) and central differences in the rest, because the unscented set sees
each contact's kink only through the Cholesky columns' share of its immersion (the skids'
wet fraction 0.80 / 0.68 against the truth's 0.73 / 0.63). Process noise
is additive (van Loan on the linear part), as filterpy's UKF assumes; the update draws its
sigma points from the predicted mean and covariance with that noise in it (the additive-noise
UKF, Wan & van der Merwe 2000, where filterpy's update would reuse the propagated points,
which carry none). Cost: about 1.9 ms per
5 ms step on sealab_three_wing (59 states with 20 anti-alias states, 119 sigma points; 1.65 ms
without the roughness, whose wet share takes one more contact evaluation) on a 2-core
machine, 5.3 times the linear filter's 0.35 ms (44 states; ``bench/bench_state_filters.py``).
"""
import contextlib
import math

import numpy as np
import scipy.linalg
from scipy.special import ndtr
from filterpy.common import van_loan_discretization
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter, unscented_transform

from sealab_ros.core import state_filter as sf
from sealab_ros.core.contact_transform import ContactSubspaceTransform
from sealab_ros.core.errors import InputError, require_range
from sealab_ros.core.integrators import Integrator, foh_discretisation
from sealab_ros.core.scenario import startup_ramp

_SOURCE = 'UnscentedStateFilter'
#: Longest sub-step (s) of the process model. One 5 ms ETD2RK step from the true state of
#: sealab_cruise is off by 0.41 mm in skid heave whether taken in one or five sub-steps (the
#: sea's unknown evolution, not the integration, dominates), so the 200 Hz step is one.
MAX_SUBSTEP = 0.005
#: Sigma-point spread (Wan & van der Merwe 2000 suggest 1e-3 .. 1; the widest samples the
#: contact's kink, not only the tangent at the mean: sealab_cruise, 20 s, NEES 209 at 1.0 and
#: 370 at 0.5, 1e7 at 0.1). Since the update draws its points with the process noise, 5 kn,
#: seeds 1-3, 30 s: NEES 16.7 / 20.0 / 23.4 at 1.0 with heave errors of 3.4-5.7 mm; 22.2 /
#: 22.4 / 32.3 at 0.8 (5.6-6.3 mm); 25.2 / 32.5 / 19.1 at 1.3 (5.2-7.2 mm).
UKF_ALPHA = 1.0
#: ``make_state_filter(kind='auto')`` takes this filter for a vessel whose contacts are dry (or
#: pull) for more than this fraction of the design sea's linear response
#: (:func:`lift_off_fraction`): a craft that jumps. Measured (30 s, seeds 1-3, cabin heave rms
#: error KF / UKF): sealab_cruise at 5 kn, fraction 1.00, 10.6 / 4.3 mm (NIS 3.4 / 4.9 of 7);
#: the rescue catamaran's contacts lift off for a while but mostly stay wet, and there the UKF
#: is no better or fails: default 0.49, 13.0 / 15.2 mm at 3-4 times the cost; the 0.8 Hz
#: impact sea 0.34, 146 mm / a UKF that diverges on every seed (22 s); rescue_measured_in
#: 0.86, no UKF at all (its design sea has no linear sea force to fit the UKF's). At 0.01 (the
#: earlier bound) all four took the UKF.
LIFT_OFF_FRACTION = 0.95
#: Corner of the noise colouring the probe elevation, as a multiple of w0: high, the elevation
#: rate at speed is rough over a filter step.
PROBE_COLOUR_RATIO = 20.0
#: kappa of the sigma points (0: no negative weight beyond the scaled set's own).
UKF_KAPPA = 0.0
#: The drift force's std as a fraction of the sea force's (the linear filter's is
#: state_filter.DRIFT_FRACTION, 0.1, an allowance for the lift its linear contacts cannot
#: rectify). This filter has the contacts' own force; at 0.1 the drift states on the skids of
#: sealab_cruise took -4.7 and -2.8 kN that the truth does not have, with the heaves 17 mm low.
UKF_DRIFT_FRACTION = 0.01
#: The UKF's sensor-error update (state_filter.SENSOR_ERROR_UPDATES): the cross-axis terms
#: corrected, the scale factors considered.
UKF_SENSOR_ERROR_UPDATE = 'estimate_misalignment'
#: Whether the IMUs' white noise is carried through the anti-alias states (coloured, as the
#: sensor puts it out) rather than as white noise of the readings (R).
ANTIALIAS_NOISE = True
#: Default ``contact_gate`` (UnscentedStateFilter.gate_contacts): a lift-off contact whose
#: immersion the Gaussian puts above zero with less than this probability is held dry at
#: every sigma point. Off (0): at 1e-4 sealab's rates are better at 5 kn, but its ensemble
#: NEES turns optimistic (19.4 -> 27.9 of 20, 96.9 -> 20.7 % of steps in band) and at the
#: shipped 10 kn, where the keels do get wet, the pick's heave-rate estimate is worse (35.2 ->
#: 54.5 mm/s; docs/estimator.md item 19).
CONTACT_GATE = 0.0
#: How the Gaussian is carried through the process model and the readings: 'contact'
#: (contact_transform: quadrature in the contacts' and end stops' subspace, the rest by central
#: differences) or 'unscented' (Merwe's scaled sigma points on the whole state). sealab_cruise
#: at 5 kn, seeds 1-3, 30 s, after 10 s: NEES (dim 20) 37.2 / 29.6 / 42.4, heave rms error
#: 3.1-3.5 mm, the skids' wet fraction 0.736 / 0.623 against the truth's 0.734 / 0.626
#: (unscented 0.80 / 0.68); docs/estimator.md item 12. It was the more consistent while the
#: unscented update reused points without the process noise (58.8 / 55.7 / 66.2); since that
#: was fixed the unscented one is (16.7 / 20.0 / 23.4, 3.4-5.7 mm; item 17).
#: Not the default: in the closed loop (which it holds since the IMU sample at a damper switch
#: is read with the damping before it, docs/estimator.md item 13) it gained nothing for 1.75 x
#: the cost (bench_control, 10 kn skyhook on-off from the estimate: 41.3 % against 43.8 %).
UKF_TRANSFORMS = ('contact', 'unscented')
UKF_TRANSFORM = 'unscented'
#: Quadrature points of the 'contact' transform, and whether the set turns by a random
#: rotation every call. Fixed, 128 read NEES 47 / 31 / 47 and heave errors up to 7.3 mm, 256
#: 40.6 on seed 1 (5.0 mm), 512 and 1024 agree (36 / 28 / 44); 256 redrawn every step 37 /
#: 29 / 43, 256 rotated 37.2 / 29.6 / 42.4 (heave 3.1-3.5 mm) at 0.8 of 512's cost (10 kn,
#: seeds 1 / 3: 249 / 196, heave 26 / 53 mm, against 512 fixed 294 / 243 and 36 / 63 mm).
CONTACT_POINTS = 256
CONTACT_ROTATE = True


def lift_off_fraction(model, u, ud, dt):
    """Fraction of a sea record's samples in which the vessel's linear response has a lift-off
    contact dry or pulling (the test of ``simulate._linear_solution_valid``, per sample)."""
    if not np.any(model.con_lift_off):
        return 0.0
    integrator = Integrator(model, dt, 'exact')
    x = integrator.solve_linear(np.zeros(2 * model.n), integrator.linear_forces(u, ud))
    n, nl = model.n, integrator.nonlinear
    sc = x[:, :n] @ model.con_G.T + u @ model.con_H.T
    scd = x[:, n:] @ model.con_G.T + ud @ model.con_H.T
    immersion = model.con_immersion - sc
    total = model.con_preload - nl.k_ref * sc - nl.c_ref * scd
    lift = model.con_lift_off
    off = (immersion[:, lift] <= 0.0) | (total[:, lift] < 0.0)
    return float(np.mean(np.any(off, axis=1)))


def _resonator_covariance(w0, zeta, colour_ratio):
    """(A, X) of the probe resonator [u, u', eta] and its stationary covariance (unit noise)."""
    wc = colour_ratio * w0
    A = np.array([[0.0, 1.0, 0.0], [-w0 * w0, -2.0 * zeta * w0, 1.0], [0.0, 0.0, -wc]])
    B = np.array([[0.0], [0.0], [math.sqrt(2.0 * wc)]])
    return A, scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)


def probe_sea_model(model, u, ud, dt, lag, colour_ratio=PROBE_COLOUR_RATIO):
    """(std (n_probes,), w0, zeta, roughness (n_probes,)) of the elevation at the probes,
    fitted to a sea record.

    What the skids feel over a filter step is the elevation rate ``u'``: at 25 m/s it is rough
    (sealab_cruise: std 3.4 m/s, its 5 ms increments as large). The resonator is fitted to
    the record's ratio ``std(u') / std(u)`` (Rice's frequency) and to the correlation of
    ``u'`` over ``lag`` seconds (the filter step), the model's from its stationary covariance
    ``X`` (Lyapunov) and ``corr(tau) = [expm(A tau) X]_{u'u'} / X_{u'u'}``.

    ``roughness`` is the std of what the rate at an instant has beyond its mean over the step
    before, ``u'(t) - (u(t) - u(t - lag)) / lag`` (sealab_cruise at 5 and 10 kn: 2.7 m/s, the
    short waves). The plant integrates it; an accelerometer on a wet contact samples its
    damping force at an instant, which the filter's one rate per step cannot follow: it is
    read as noise of those readings (UnscentedStateFilter, ``probe_roughness``).
    """
    from scipy import optimize
    p = model.n_probes
    elevation, rate = np.asarray(u, float)[:, :p], np.asarray(ud, float)[:, :p]
    std = elevation.std(axis=0)
    if not np.all(std > 0):
        raise InputError(_SOURCE, 'sea record', 'calm probe', 'every probe must see the sea')
    k = max(1, int(round(lag / dt)))
    if len(elevation) <= 2 * k:
        raise InputError(_SOURCE, 'sea record', f'{len(elevation)} samples',
                         f'must be longer than two filter steps ({2 * k + 1} samples or more)')
    roughness = (rate[k:] - (elevation[k:] - elevation[:-k]) / (k * dt)).std(axis=0)
    rice = float(np.mean(rate.std(axis=0) / std))
    centred = rate - rate.mean(axis=0)
    corr = float(np.mean(np.sum(centred[k:] * centred[:-k], axis=0)
                         / np.sum(centred * centred, axis=0)))

    def residual(params):
        w0, zeta = np.exp(params)
        A, X = _resonator_covariance(w0, zeta, colour_ratio)
        model_corr = (scipy.linalg.expm(A * k * dt) @ X)[1, 1] / X[1, 1]
        return [math.log(math.sqrt(X[1, 1] / X[0, 0]) / rice), model_corr - corr]
    fit = optimize.least_squares(residual, [math.log(rice), math.log(0.3)],
                                 bounds=([-10.0, math.log(0.01)], [10.0, math.log(5.0)]))
    w0, zeta = (float(v) for v in np.exp(fit.x))
    return std, w0, zeta, roughness


class BatchUnscentedKalmanFilter(UnscentedKalmanFilter):
    """filterpy's UKF with its two per-sigma-point loops done on all points at once.

    ``compute_process_sigmas`` (filterpy calls ``fx`` per point) propagates the whole sigma set
    through ``propagate(sigmas, dt)``; ``cross_variance`` (a loop of outer products) is the
    same sum ``sum_i Wc_i (X_i - x)(Z_i - z)^T`` as one product. Predict, update and the
    unscented transform are filterpy's.
    """

    def __init__(self, propagate, **kwargs):
        super().__init__(fx=None, **kwargs)
        self._propagate = propagate

    def compute_process_sigmas(self, dt, fx=None, **fx_args):
        sigmas = self.points_fn.sigma_points(self.x, self.P)
        self.sigmas_f = self._propagate(sigmas, dt)

    def cross_variance(self, x, z, sigmas_f, sigmas_h):
        return ((sigmas_f - x) * self.Wc[:, None]).T @ (sigmas_h - z)


class UnscentedStateFilter(sf.StateFilter):
    """UKF of a vessel's full state with the core model's nonlinear contacts (module doc).

    ``probe_std`` (n_probes,), ``probe_frequency`` (rad/s) and ``probe_damping_ratio`` set the
    sea-elevation model (:func:`probe_sea_model`); ``sea_force_std`` and ``wave_frequency``
    (as for StateFilter) only the drift force's scale. ``probe_roughness`` (m/s, one or one per
    probe) is the rate roughness read as noise of a wet contact's readings. ``sea_ramp_time``
    (s): the scenario's start-up ramp, in which the sea's noise is the full sea's times the
    ramp squared (a filter that takes the full sea from the first step while the plant's
    ramps in expects lift from crests that are not there: sealab_cruise at 10 kn, seed 3, 20
    s, the hull heave 128 mm rms off in the ramp and 232 mm after 10 s, against 12 and 84 mm
    told of it). Other arguments as StateFilter.
    """

    #: Its readings clip as the IMU does (readings): a clipped reading is fused.
    rejects_saturation = False

    def __init__(self, model, dt, sea_force_std, wave_frequency, probe_std, probe_frequency,
                 probe_damping_ratio, **kwargs):
        self.probe_std = np.asarray(probe_std, float).reshape(-1)
        if self.probe_std.shape != (model.n_probes,) or not np.all(np.isfinite(self.probe_std)):
            raise InputError(_SOURCE, 'probe_std', probe_std,
                             f'must be {model.n_probes} finite values (m), one per probe')
        self.probe_frequency = float(probe_frequency)
        self.probe_damping_ratio = float(probe_damping_ratio)
        self.nonlinear = Integrator(model, MAX_SUBSTEP, 'exact').nonlinear
        kwargs.setdefault('antialias_states', True)
        kwargs.setdefault('antialias_noise', ANTIALIAS_NOISE)
        # Not the linear filter's 'consider': with every term considered sealab's ensemble
        # NIS fell from 5.48 to 4.93 of 7 (74 -> 56 % of steps in band), NEES 60.5 -> 59.1.
        kwargs.setdefault('sensor_error_update', UKF_SENSOR_ERROR_UPDATE)
        if kwargs['antialias_noise'] not in (True, False):
            raise InputError(_SOURCE, 'antialias_noise', kwargs['antialias_noise'],
                             'must be True or False (noise states are the linear filter\'s)')
        self.drift_fraction = require_range(_SOURCE, 'drift_fraction',
                                            kwargs.pop('drift_fraction', UKF_DRIFT_FRACTION),
                                            low=0.0)
        self.sea_ramp_time = require_range(_SOURCE, 'sea_ramp_time',
                                           kwargs.pop('sea_ramp_time', 0.0), low=0.0,
                                           high=3600.0, unit='s')
        self.transform = kwargs.pop('transform', UKF_TRANSFORM)
        if self.transform not in UKF_TRANSFORMS:
            raise InputError(_SOURCE, 'transform', self.transform,
                             f'must be one of {UKF_TRANSFORMS}')
        self.contact_gate = require_range(_SOURCE, 'contact_gate',
                                          kwargs.pop('contact_gate', CONTACT_GATE),
                                          low=0.0, high=1.0)
        self.held_dry = None
        roughness = kwargs.pop('probe_roughness', 0.0)
        allowed = f'must be one or {model.n_probes} finite values >= 0 (m/s), one per probe'
        try:
            self.probe_roughness = np.array(np.broadcast_to(
                np.asarray(roughness, float), (model.n_probes,)))
        except (TypeError, ValueError):
            raise InputError(_SOURCE, 'probe_roughness', roughness, allowed) from None
        if not np.all(np.isfinite(self.probe_roughness) & (self.probe_roughness >= 0.0)):
            raise InputError(_SOURCE, 'probe_roughness', roughness, allowed)
        super().__init__(model, dt, sea_force_std, wave_frequency, **kwargs)
        self._rough_gain = self._roughness_gain()
        lift = model.con_lift_off
        # Each lift-off contact's clearance G q + H u and its rate (immersion = reference -
        # clearance), for gate_contacts.
        self._clearance_rows, self._clearance_rate_rows = self._state_rows(
            model.con_G[lift], model.con_H[lift, :model.n_probes])

    # -- layout: [q, v, u, u', eta (per probe), e, anti-alias, biases, sensor terms] ----------

    def _build_channels(self):
        super()._build_channels()
        n, p = self.n, self.model.n_probes
        n_linear = self.n_motion             # with the anti-alias states (StateFilter's)
        n_aa = self.n_imu_rows * self.aa_order
        n_motion = 2 * n + 3 * p + n + n_aa
        shift = n_motion - n_linear       # the linear filter's force and drift states replaced
        self.slice_u = slice(2 * n, 2 * n + p)
        self.slice_ud = slice(2 * n + p, 2 * n + 2 * p)
        self.slice_eta = slice(2 * n + 2 * p, 2 * n + 3 * p)
        self.slice_e = slice(2 * n + 3 * p, 3 * n + 3 * p)
        self.slice_aa = slice(3 * n + 3 * p, n_motion)
        self.slice_d_int = self.slice_d = slice(0, 0)    # no force resonator states
        for name in ('slice_accel_bias', 'slice_gyro_bias', 'slice_accel_sensor',
                     'slice_gyro_sensor'):
            old = getattr(self, name)
            setattr(self, name, slice(old.start + shift, old.stop + shift))
        self.dim_x += shift
        self.n_motion = n_motion
        self._term_col = self._term_col + shift
        labels, probes = self.model.dof_labels, self.model.probe_names
        channels = [f'{mt}.{sf.AXES[a]}' for mt, a in self.accel_channels] + [
            f'{mt}.w{sf.AXES[a]}' for mt, a in self.gyro_channels]
        self.state_names = tuple(
            [f'q:{d}' for d in labels] + [f'v:{d}' for d in labels]
            + [f'u:{pr}' for pr in probes] + [f'ud:{pr}' for pr in probes]
            + [f'eta:{pr}' for pr in probes] + [f'e:{d}' for d in labels]
            + [f'aa{k}:{ch}' for ch in channels for k in range(self.aa_order)]
            + list(self.state_names[n_linear:]))

    def _roughness_gain(self):
        """(n_imu_rows, n_contacts): std of each IMU row's sensing-element reading per wet
        contact, from the rate roughness at the contact's probe (``probe_roughness``) through
        the contact's damping (``c_c (H u')``) and the row's specific force per unit contact
        force (``r M^-1 G_c``; the rates do not jump with a force)."""
        m = self.model
        p = m.n_probes
        gain = np.zeros((self.n_imu_rows, len(m.contact_names)))
        if not len(m.contact_names) or not np.any(self.probe_roughness > 0.0):
            return gain
        damping = m.con_c0 + m.con_c_u * m.reference_speed
        force_std = damping * np.sqrt((m.con_H[:, :p] ** 2) @ self.probe_roughness ** 2)
        per_force = m.M_inv @ m.con_G.T                        # (n, n_contacts)
        for row, (mount, axis) in enumerate(self.accel_channels):
            kin = m.mounts[mount]
            gain[row] = np.abs((kin.surge_q, kin.sway_q, kin.vertical_q)[axis] @ per_force) \
                * force_std
        return gain

    def gate_contacts(self, x, P, dt):
        """Hold dry (``held_dry``, used by nonlinear_force until the next call) each lift-off
        contact whose immersion, linear in the state and so Gaussian under (x, P), is above
        zero with probability below ``contact_gate`` at the start and at the end of a step of
        dt (the immersion carried on at its rate). The sigma points sample a tail with weight
        1/(2 (n + lambda)) each (1/118 on sealab_three_wing), so a contact the Gaussian puts
        out of the water all but surely is wet at some of them: ungated, sealab's keels at 5 kn
        (never wet in the plant) at 72 % of the steps, their 8 kN s/m damping on a sea rate
        drawn at 7.7 sigma (26 m/s) pushing the hull; the hull z reading's predicted spread
        is 0.26 (m/s^2)^2 for innovations of 0.047, gated 0.028 for 0.012 (docs/estimator.md
        item 19, which says why the gate is off by default)."""
        if not self.contact_gate or not len(self._clearance_rows):
            self.held_dry = None
            return
        lift = self.model.con_lift_off
        reference = self.model.con_immersion[lift]
        wet = np.zeros(len(reference))
        for T in (self._clearance_rows, self._clearance_rows + dt * self._clearance_rate_rows):
            std = np.sqrt(np.maximum(np.einsum('ij,jk,ik->i', T, P, T), 0.0))
            mean = reference - T @ x
            with np.errstate(divide='ignore', invalid='ignore'):
                p = np.where(std > 0.0, ndtr(mean / std), (mean > 0.0).astype(float))
            wet = np.maximum(wet, p)
        held = np.zeros(len(self.model.contact_names), bool)
        held[lift] = wet < self.contact_gate
        self.held_dry = held if held.any() else None

    def contacts_wet(self, X):
        """(N, n_contacts) whether each contact pushes at states X (a contact that does not
        lift off always does)."""
        _, state = self.nonlinear_force(X, want_state=True)
        return (state.contact_force > 0.0) | ~self.model.con_lift_off

    def roughness_variance(self, X, weights):
        """(n_imu_rows,) variance the rate roughness adds to each row's sensing element at
        sigma points X (weights: their mean weights): each contact's share by the weight of
        the points in which it is wet."""
        if not np.any(self._rough_gain):
            return np.zeros(self.n_imu_rows)
        wet = np.clip(weights @ self.contacts_wet(X), 0.0, 1.0)
        return (self._rough_gain ** 2) @ wet

    def nonlinear_subspace(self):
        """(m, dim_x) T: the linear combinations of the state the nonlinear forces read
        (NonlinearForces): each lift-off contact's clearance ``G q + H u`` and its rate, and,
        where the suspensions have end stops, each stroke and its rate."""
        m, p = self.model, self.model.n_probes
        rows = list(self._state_rows(m.con_G[m.con_lift_off], m.con_H[m.con_lift_off, :p]))
        if self.nonlinear.has_stops:
            rows += self._state_rows(m.sus_G, m.sus_H[:, :p])
        return np.vstack(rows)

    def _state_rows(self, G, H):
        """(T, T') (len(G), dim_x): ``G q + H u`` and its rate ``G q' + H u'`` as rows on
        the state."""
        T, Td = np.zeros((2, len(G), self.dim_x))
        T[:, self.slice_q], T[:, self.slice_u] = G, H
        Td[:, self.slice_v], Td[:, self.slice_ud] = G, H
        return T, Td

    def _probe_gain(self):
        """Std of u for unit-std eta noise (stationary Lyapunov solution of the resonator)."""
        _, X = _resonator_covariance(self.probe_frequency, self.probe_damping_ratio,
                                     PROBE_COLOUR_RATIO)
        return math.sqrt(X[0, 0])

    def continuous_matrices(self, c=None):
        """(A, G, C, sigma) of the linear part ``x' = A x + G w`` (nominal damping: the damping
        commanded is in Q_nl, as in the plant)."""
        m, n, p = self.model, self.n, self.model.n_probes
        A = np.zeros((self.dim_x, self.dim_x))
        sq, sv, su, sud = self.slice_q, self.slice_v, self.slice_u, self.slice_ud
        A[sq, sv] = np.eye(n)
        A[sv, sq] = -m.M_inv @ m.K
        A[sv, sv] = -m.M_inv @ m.C
        A[sv, su] = m.M_inv @ m.E_u[:, :p]
        A[sv, sud] = m.M_inv @ m.E_v[:, :p]
        A[sv, self.slice_e] = m.M_inv
        A[self.slice_e, self.slice_e] = -np.eye(n) / sf.DRIFT_TIME
        w0, zeta = self.probe_frequency, self.probe_damping_ratio
        wc = PROBE_COLOUR_RATIO * w0
        A[su, sud] = np.eye(p)
        A[sud, su] = -w0 * w0 * np.eye(p)
        A[sud, sud] = -2.0 * zeta * w0 * np.eye(p)
        A[sud, self.slice_eta] = np.eye(p)
        A[self.slice_eta, self.slice_eta] = -wc * np.eye(p)
        # Anti-alias states: set by propagate(), not by A; a decay keeps the Lyapunov
        # solutions of the stationary prior defined.
        A[self.slice_aa, self.slice_aa] = -np.eye(self.slice_aa.stop - self.slice_aa.start) \
            / self.dt
        sigma = np.maximum(self.sea_force_std, self.disturbance_floor * np.diag(m.M))
        G = np.zeros((self.dim_x, self.dim_x))
        G[self.slice_eta, self.slice_eta] = np.diag(math.sqrt(2.0 * wc) * self.probe_std
                                                    / self._probe_gain())
        G[self.slice_e, self.slice_e] = np.diag(math.sqrt(2.0 / sf.DRIFT_TIME)
                                                * self.drift_fraction * sigma)
        # The anti-alias states carry no noise of their own; a small floor keeps P definite.
        G[self.slice_aa, self.slice_aa] = sf.ANTIALIAS_STATE_NOISE * np.eye(
            self.slice_aa.stop - self.slice_aa.start)
        G[self.slice_accel_bias, self.slice_accel_bias] = self.accel_bias_walk * np.eye(
            self.n_accel_bias)
        G[self.slice_gyro_bias, self.slice_gyro_bias] = self.gyro_bias_walk * np.eye(
            self.n_gyro_bias)
        return A, G, m.C, sigma

    # -- process model: the core's nonlinear right-hand side ---------------------------------

    def _substep_matrices(self, h):
        """(Phi, Gamma0, Gamma1) of ETD2RK for a sub-step h: ``x1 = Phi x0 + Gamma0 Q0 +
        Gamma1 (Q1 - Q0)`` for a generalised force linear from Q0 to Q1 over the step
        (the integrators' first-order-hold discretisation: Gamma0 = Bd0 + Bd1, Gamma1 = Bd1)."""
        def build():
            A, _, _, _ = self.continuous_matrices()
            B = np.zeros((self.dim_x, self.n))
            B[self.slice_v] = self.model.M_inv
            Phi, Bd0, Bd1 = foh_discretisation(A, B, h)
            return Phi, Bd0 + Bd1, Bd1
        return self._cached(self._transition_cache, ('sub', round(h, 12)), build)

    def nonlinear_force(self, X, want_state=False):
        """Q_nl (N, n) of the core model at states X (N, dim_x), at the damping in force
        (with ``want_state``, and the elements' ElementState)."""
        n, p = self.n, self.model.n_probes
        u = np.zeros((len(X), self.model.n_inputs))
        ud = np.zeros_like(u)
        u[:, :p] = X[:, self.slice_u]
        ud[:, :p] = X[:, self.slice_ud]
        return self.nonlinear(X[:, :n], X[:, n:2 * n], u, ud, self.damping,
                              want_state=want_state, held_dry=self.held_dry)

    def propagate(self, X, dt):
        """States X (N, dim_x) after dt seconds of the core model (ETD2RK sub-steps), the
        anti-alias states advanced one IMU sample per filter period by the sensing element's
        output at the start of it."""
        X = np.array(X, float)
        periods = self._imu_samples(dt) if self.antialias_states else 1
        h = dt / periods
        steps = max(1, int(math.ceil(h / MAX_SUBSTEP - 1e-9)))
        Phi, G0, G1 = self._substep_matrices(h / steps)
        for period in range(periods):
            if self.antialias_states:
                with self.at_sample_damping() if period == 0 else contextlib.nullcontext():
                    v = self.element_output(X)
                S = X[:, self.slice_aa].reshape(len(X), self.n_imu_rows, self.aa_order)
                S_next = S @ self.aa_A.T + v[:, :, None] * self.aa_B
            for _ in range(steps):
                Q0 = self.nonlinear_force(X)
                Xp = X @ Phi.T + Q0 @ G0.T
                X = Xp + (self.nonlinear_force(Xp) - Q0) @ G1.T
            if self.antialias_states:
                X[:, self.slice_aa] = S_next.reshape(len(X), -1)
        return X

    def element_output(self, X):
        """(N, n_imu_rows) what each IMU channel's sensing element puts out at states X, in
        the filter's convention (z less g): the motion through (I + T), plus bias, clipped
        to the full scale."""
        read = X @ self._motion_rows().T
        # The nonlinear acceleration M^-1 Q_nl seen by each IMU row.
        acc_nl = self.nonlinear_force(X) @ self.model.M_inv.T
        for k, (mount, axis) in enumerate(self.accel_channels):
            kin = self.model.mounts[mount]
            read[:, k] += acc_nl @ (kin.surge_q, kin.sway_q, kin.vertical_q)[axis]
        out = read.copy()
        if len(self._term_col):
            np.add.at(out.T, self._term_row, (X[:, self._term_col] * read[:, self._term_source]).T)
        out += X[:, slice(self.slice_accel_bias.start, self.slice_gyro_bias.stop)]
        if self.antialias_states:
            offset, fs = self._aa_offset, self._aa_full_scale
            out = np.clip(out + offset, -fs, fs) - offset
        return out

    def readings(self, X):
        """Noise-free readings (N, dim_z) at states X: IMU rows (through the anti-alias
        states, or with its moment expansion), then strokes."""
        Z = np.empty((len(X), self.dim_z))
        v = self.element_output(X)
        k = self.n_imu_rows
        if self.antialias_states:
            S = X[:, self.slice_aa].reshape(len(X), k, self.aa_order)
            # The output register saturates as well (the filter can overshoot the clip).
            offset, fs = self._aa_offset, self._aa_full_scale
            Z[:, :k] = np.clip(S @ self.aa_C + self.aa_D * v + offset, -fs, fs) - offset
        else:
            Z[:, :k] = v
        p = self.model.n_probes
        Z[:, k:] = X[:, :self.n] @ self.model.sus_G.T \
            + X[:, self.slice_u] @ self.model.sus_H[:, :p].T
        return Z

    def start_antialias(self, X):
        """Anti-alias states of sigma points X at their steady state for the element's
        output (the IMU model starts its filter so)."""
        if self.antialias_states:
            v = self.element_output(X)
            X[:, self.slice_aa] = (v[:, :, None] * self.aa_steady).reshape(len(X), -1)
        return X

    def acceleration(self, x=None):
        """q'' of the core model at state x (default the estimate): sea, contacts, damping."""
        x = self.state_vector if x is None else np.asarray(x, float)
        m, n, p = self.model, self.n, self.model.n_probes
        q, v = x[:n], x[n:2 * n]
        force = (m.E_u[:, :p] @ x[self.slice_u] + m.E_v[:, :p] @ x[self.slice_ud]
                 + self.nonlinear_force(x[None, :])[0] + x[self.slice_e])
        return m.M_inv @ (force - m.K @ q - m.C @ v)

    # -- filter --------------------------------------------------------------------------------

    def transition(self, dt):
        """(F, Q, B) of the linear part over dt (Q is the UKF's additive process noise)."""
        def build():
            A, G, _, _ = self.continuous_matrices()
            F, Q = van_loan_discretization(A, G, dt)
            if self.antialias_states and self.antialias_noise:
                # The sensor noise of each IMU sample the step spans, through the filter.
                Q[self.slice_aa, self.slice_aa] += self._antialias_noise_block(dt)
            return F, 0.5 * (Q + Q.T), None
        return self._cached(self._transition_cache, ('lin', round(float(dt), 12)), build)

    def _sea_noise(self, dt):
        """The part of the transition's Q that the probes' sea noise makes (van Loan with
        only that input)."""
        def build():
            A, G, _, _ = self.continuous_matrices()
            only = np.zeros_like(G)
            only[self.slice_eta, self.slice_eta] = G[self.slice_eta, self.slice_eta]
            _, Q = van_loan_discretization(A, only, dt)
            return 0.5 * (Q + Q.T)
        return self._cached(self._transition_cache, ('sea', round(float(dt), 12)), build)

    def _damping_key(self):
        return ()     # the damping is in Q_nl, not in the matrices

    def sigma_point_set(self):
        """The sigma-point set (Merwe's scaled set on the Cholesky factor of P). Which
        directions it samples the contacts' kink in matters: with the symmetric or the
        eigenvector square root of P the sealab NEES reads 51-154 per seed against 56-66
        (docs/estimator.md item 11, ``bench/bench_ukf_transform.py``)."""
        return MerweScaledSigmaPoints(self.dim_x, alpha=UKF_ALPHA, beta=2.0, kappa=UKF_KAPPA)

    def reset(self, initial=None):
        """Start again at the mean state with the prior covariance (``initial``: 'rest' or
        'stationary', default the filter's own), as StateFilter.reset."""
        if initial is not None and initial not in sf.INITIAL_PRIORS:
            raise InputError(_SOURCE, 'initial', initial, f'must be one of {sf.INITIAL_PRIORS}')
        ukf = BatchUnscentedKalmanFilter(self.propagate, dim_x=self.dim_x, dim_z=self.dim_z,
                                         dt=self.dt, hx=self._hx, points=self.sigma_point_set())
        ukf.x = np.zeros(self.dim_x)
        chosen, self.initial = self.initial, initial or self.initial
        try:
            ukf.P = self.prior_covariance()
        finally:
            self.initial = chosen
        self._rough_var = np.zeros(self.n_imu_rows)
        self.held_dry = None
        T = self.nonlinear_subspace() if self.transform == 'contact' else np.zeros((0, 0))
        self._contact = ContactSubspaceTransform(
            T, CONTACT_POINTS, rotate=CONTACT_ROTATE) if len(T) else None
        ukf.R = self.R.copy()
        _, ukf.Q, _ = self.transition(self.dt)
        self.kf = ukf
        self.t = None
        self.steps = 0
        self._sample_damping = None
        self.last_nis = None
        self.last_used = np.zeros(self.dim_z, bool)

    def _hx(self, x):
        raise RuntimeError('the readings of all sigma points are computed at once (readings): '
                           'filterpy\'s per-point update is not used')

    def step(self, t, imu=None, strokes=None):
        t = float(t)
        ukf = self.kf
        if self.t is not None:
            dt = t - self.t
            if not 0.0 < dt <= sf.MAX_STEP:
                raise InputError(_SOURCE, 't', t, f'must be later than the previous step '
                                 f'{self.t!r} by at most {sf.MAX_STEP:g} s (reset first)')
            _, Q, _ = self.transition(dt)
            if t < self.sea_ramp_time:
                # The sea ramps in (the scenario's start-up ramp): its noise as the ramp's
                # square at the step.
                ramp = float(startup_ramp(np.array([t]), self.sea_ramp_time)[0][0])
                Q = Q - (1.0 - ramp * ramp) * self._sea_noise(dt)
            if self.antialias_states and np.any(self._rough_var):
                # The roughness of the last sample read enters the anti-alias states.
                Q = Q.copy()
                aa = self.slice_aa
                Q[aa, aa] += np.kron(np.diag(self._rough_var),
                                     np.outer(self.aa_B, self.aa_B))
            ukf.Q = Q
            self.gate_contacts(ukf.x, ukf.P, dt)
            if self._contact is None:
                ukf.predict(dt=dt)
                # The update's points from the prior with Q in it: filterpy's update reuses
                # the propagated points, which carry no process noise, so S and Pxz left out
                # H Q H^T and Q H^T (sealab_cruise 5 kn ensemble NEES 60.5 -> 19.4 of 20).
                ukf.sigmas_f = ukf.points_fn.sigma_points(ukf.x, ukf.P)
            else:
                X = self._contact.points(ukf.x, ukf.P)
                ukf.x, P, _ = self._contact.moments(X, self.propagate(X, dt))
                ukf.P = P + Q
            self.gate_contacts(ukf.x, ukf.P, 0.0)
        else:
            # First call: no prediction, the sigma points of the prior are the update's, their
            # anti-alias states at the steady state of their own readings.
            self.gate_contacts(ukf.x, ukf.P, 0.0)
            ukf.sigmas_f = self.start_antialias(ukf.points_fn.sigma_points(ukf.x, ukf.P))
            if self.antialias_states:
                ukf.x = ukf.Wm @ ukf.sigmas_f
                d = ukf.sigmas_f - ukf.x
                aa = self.slice_aa
                jitter = np.zeros(self.dim_x)
                jitter[aa] = (sf.ANTIALIAS_STATE_NOISE * math.sqrt(self.dt)) ** 2
                ukf.P = (d * ukf.Wc[:, None]).T @ d + np.diag(jitter)
                # The filtered sensor noise already in the states at the start.
                ukf.P[aa, aa] += self._antialias_start_noise()
        z, used = self.measurement_vector(imu, strokes)
        if self._contact is None:
            X, weights = ukf.sigmas_f, ukf.Wm
        else:
            # The prior's own points: the process model's do not sample it as the transform
            # does.
            X = self._contact.points(ukf.x, ukf.P)
            weights = self._contact.quadrature_weights
        self._rough_var = self.roughness_variance(X, weights)
        if used.any():
            R = self.R.copy()
            k = np.arange(self.n_imu_rows)
            R[k, k] += (self.aa_D ** 2 if self.antialias_states else 1.0) * self._rough_var
            self._update(z[used], X, self.readings(X)[:, used], R[np.ix_(used, used)])
            y = ukf.y
            with np.errstate(over='ignore', invalid='ignore'):
                self.last_nis = float(y @ np.linalg.solve(ukf.S, y))
        else:
            self.last_nis = 0.0
        ukf.P = 0.5 * (ukf.P + ukf.P.T)
        self.last_used = used
        self.t = t
        self.steps += 1
        self._sampled()
        return self.x

    def _update(self, z, X, sigmas_h, R):
        """The update from the readings sigmas_h at points X (the contact transform's
        moments, or filterpy's unscented transform and cross-covariance) with the considered
        states' gain rows at zero (Schmidt): ``P - K Pxz' - Pxz K' + K S K'`` holds for any
        gain. A scale factor trades against the unknown amplitude of the sea (state_filter,
        sensor_error_update); estimated, sealab_cruise's hull z scale factor went 1.6 % off
        at e^2/P 850."""
        ukf = self.kf
        if self._contact is None:
            zp, S = unscented_transform(sigmas_h, ukf.Wm, ukf.Wc, R)
            Pxz = ukf.cross_variance(ukf.x, zp, X, sigmas_h)
        else:
            zp, S, Pxz = self._contact.moments(X, sigmas_h)
            S = S + R
        K = np.linalg.solve(S, Pxz.T).T
        K[self.considered_states] = 0.0
        y = z - zp
        ukf.x = ukf.x + K @ y
        KPxz = K @ Pxz.T
        ukf.P = ukf.P - KPxz - KPxz.T + K @ S @ K.T
        ukf.y, ukf.S, ukf.K = y, S, K

    # -- results (the UKF's x is 1-D) ----------------------------------------------------------

    @property
    def state_vector(self):
        return self.kf.x


def choose_filter(model, u, ud, internal_dt):
    """('ukf' or 'kf', lift-off fraction) for a design sea record: the UKF where the linear
    response has a lift-off contact dry or pulling for more than LIFT_OFF_FRACTION of the
    time (a craft that jumps)."""
    fraction = lift_off_fraction(model, u, ud, internal_dt)
    return ('ukf' if fraction > LIFT_OFF_FRACTION else 'kf'), fraction


def make_state_filter(model, dt, u, ud, internal_dt, kind='auto', sea_ramp_time=0.0,
                      semi_active=False, **kwargs):
    """The vessel's state filter for a design sea record: 'kf' (StateFilter), 'ukf'
    (UnscentedStateFilter) or 'auto' (the UKF where the linear response of the design sea has
    a lift-off contact dry or pulling for more than LIFT_OFF_FRACTION of the time).

    ``semi_active``: a semi-active law commands the dampers. The linear filter then takes the
    IMUs' anti-alias filters as states (``antialias_states``, each sample's noise a state:
    ``antialias_noise='state'``), as the UKF always does: its default moment expansion of
    them assumes a smooth acceleration, and a damper that switches at a stamp steps it
    (rescue_catamaran, dampers switched at random between 40 and 600 N s/m each 5 ms: median
    NIS 81-385 of 7 from 3 s on and a heave-rate error to 95 mm/s; as states 4.6-5.6 and
    4-20 mm/s). Under constant damping the expansion stays: it is the more consistent there
    (docs/estimator.md, the coloured sensor noise).

    The linear filter's sea model is fitted to the sea force, or, where any contact lifts
    off, to the linear model's residual along the core's nonlinear response
    (``state_filter.linear_model_residual``).

    ``sea_ramp_time``: the scenario's start-up ramp (s, from t = 0), which the UKF's sea noise
    follows (UnscentedStateFilter); the linear filter is not told of it.

    Returns (filter, kind chosen, lift-off fraction).
    """
    if kind not in ('auto', 'kf', 'ukf'):
        raise InputError(_SOURCE, 'filter', kind, "must be 'auto', 'kf' or 'ukf'")
    chosen, fraction = choose_filter(model, u, ud, internal_dt)
    if kind == 'auto':
        kind = chosen
    sea = sf.sea_model_from_record(model, u, ud, internal_dt, step=dt,
                                   accel_noise_std=sf.accel_noise_std(kwargs.get('imu'), dt),
                                   nonlinear=kind == 'kf' and fraction > 0.0)
    if kind == 'kf':
        if semi_active:
            kwargs.setdefault('antialias_states', True)
            kwargs.setdefault('antialias_noise', 'state')
        kwargs.setdefault('wave_damping_ratio', sea.damping_ratio)
        kwargs.setdefault('colour_ratio', sea.colour_ratio)
        return sf.StateFilter(model, dt, sea.force_std, sea.frequency, **kwargs), kind, fraction
    probe_std, w0, zeta, roughness = probe_sea_model(model, u, ud, internal_dt, dt)
    kwargs.setdefault('probe_roughness', roughness)
    kwargs.setdefault('sea_ramp_time', sea_ramp_time)
    return (UnscentedStateFilter(model, dt, sea.force_std, sea.frequency, probe_std, w0, zeta,
                                 **kwargs), kind, fraction)
