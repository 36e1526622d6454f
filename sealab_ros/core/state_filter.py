"""Vessel state Kalman filter: every dof of the vessel model, its rates, the sea disturbance, the
IMU biases and scale-factor/misalignment terms, from all IMUs and one stroke potentiometer per
suspension. For vessels whose contacts leave the water see ``state_ukf`` (the UKF).

Process model: the vessel's own linear equations of motion (:class:`~sealab_ros.core.model.
VesselModel`, the matrices the plant integrates, not a copy), driven by an unknown generalised
sea force ``d`` (one per dof) that is modelled as the output of Fossen's linear wave-response
model (a second-order resonator at the sea's frequency ``w0``, damping ratio ``zeta``; Fossen,
*Handbook of Marine Craft Hydrodynamics and Motion Control*, 2011, sec. 8.2.5)::

    M q'' + C(c) q' + K q = d + e                the vessel model about equilibrium
    xi' = d,   d' = -w0^2 xi - 2 zeta w0 d + eta  wave-frequency force (per dof)
    eta'' + 2 wc eta' + wc^2 eta = sqrt(4 wc^3) s_eta w     its driving noise, coloured
    e'' + 2 a e' + a^2 e = sqrt(4 a^3) sigma_e w_e, a = 2/T_e  slowly varying drift force
    b' = w_b                                     accelerometer and gyro biases (random walk)

State ``x = [q, q', xi, d, eta, eta', e, e' (n each), b_acc (n_a), b_gyro (n_g), T_acc,
T_gyro]``
(``T``: the IMUs' scale-factor and misalignment terms, below). ``w0`` is the peak of the
force spectrum of the scenario's design sea (:func:`sea_model_from_record`; the sea state, not
the plant's realisation: ``scenario.design_sea_record``). ``d`` is the
first-order (wave-frequency) force, stationary std ``sigma_d`` (``s_eta`` is set from the
Lyapunov solution of the resonator so that it is); the transfer ``d/eta = s / (s^2 + 2 zeta
w0 s + w0^2)`` has no DC gain, and the coloured ``eta`` makes ``d`` smooth over a step, as a
sea force is (white noise into the resonator makes each step's force change ~10x what the
accelerometers then see, and the innovations meaningless; first-order colour still put the
one-step noise at 61 R on a planing hull's accelerometer). The corner ``wc`` and ``zeta`` are
fitted to the record by maximum likelihood at the filter step (:func:`sea_force_fit`: a
regular sea gets zeta at the fit's floor, a JONSWAP sea ~0.01-0.09). ``e`` is Fossen's
slowly varying (second-order, mean drift) force, here also what contacts lifting off rectify
into a mean force: Gauss-Markov (Fossen 2011, sec. 8.2.5 and the bias model of sec. 11.3),
second order with the first-order process's std ``sigma_e = DRIFT_FRACTION sigma_d`` and
zero-frequency density (time constant ``T_e = DRIFT_TIME``), so smooth over a step. A constant
force on a floating body gives a constant heave offset and no acceleration, so
``e`` is what bounds the absolute heave the filter may claim to know. The
damping applied (:meth:`StateFilter.set_damping`, the coefficients commanded) is part of the
model: ``C(c) = C + G^T diag(c - c_nom) G`` enters ``A`` (so ``F``, ``Q``) and the
accelerometer rows of ``H``, rebuilt (and cached) for every damping the filter is told, on a
grid of DAMPING_LEVELS steps per damper (a continuous law tells a new value every step). It is
not a "known input" ``Q_c = -G^T diag(c - c_nom) G q'`` evaluated at the estimate: that force is
state feedback through the estimate, outside the gain's design (``K`` from the nominal-damping
``F``, ``H``), and the estimator loop ``(I - K H - K D K_c)(F + B K_c)`` it forms is unstable for
a damping far enough from nominal (rescue catamaran, two IMUs: spectral radius 1.17 at 500 N s/m
and a 20 ms step, 1.22 at 40 N s/m and 5 ms; the estimate reached 1e37 m in 10 s). What the
linear model leaves out (contacts lifting off, end stops, un-told damping changes) is part of
``d``.

Continuous ``x' = A x + G w`` is discretised exactly for the step ``T``: ``F = expm(A T)`` and
``Q`` by van Loan's method (``filterpy.common.van_loan_discretization``), on each block of states
that ``A`` or the noise couple (:func:`block_van_loan`: the biases, sensor terms and anti-alias
states are apart from the motion, and a build for a new damping costs a fifth).

Measurements (small angles; each sensor mount's rows from ``VesselModel.mounts``, each
stroke's from ``VesselModel.sus_G``: the roll and pitch lever arms are in them)::

    f_x = surge . q'' - g pitch . q + b_x          accelerometer, body axes
    f_y = sway  . q'' + g roll  . q + b_y
    f_z = g + vertical . q'' + b_z,                q'' = M^-1 (d - K q - C q')
    w_x = roll . q' + bg_x,   w_y = pitch . q' + bg_y      gyro
    s_i = G_i q                                     stroke potentiometer i

exactly as :func:`sealab_ros.core.simulate.mount_reading` forms the readings. Only axes that
see the motion are used (a heave-only pontoon's x and y axes read nothing but bias). The IMU's
anti-alias filter is in the rows: a reading is ``H_aa(d/dt) f`` with ``H_aa(s) ~ a0 + a1 s +
a2 s^2`` from the impulse response's moments (:func:`antialias_moments`; ``-a1`` is the group
delay, 6.5 ms for the default 50 Hz filter, a 10 % error on a small craft's roll rate), and
``d/dt`` of a row ``r`` of the state is ``r A``: the row is ``r (a0 I + a1 A + a2 A^2)``.

IMU errors: ``ImuModel`` reads ``(I + diag(s)) (I + M) f + b + n``. The constant part acting on
gravity is in the bias states; the part acting on the motion, ``T f_motion`` with ``T = (I +
diag(s))(I + M) - I``, is correlated with the state (not white: 1 % cross-axis of a planing
hull's 2.5 m/s^2 heave acceleration is 0.025 m/s^2, five times the white noise), so its entries
for the axes that see motion are states (random constants, prior std the preset's
``scale_factor_std`` / ``misalignment_std``; ``cov(b_a, T_az) = g var(T_az)`` because a level
IMU reads ``T_az g`` as bias). The reading is bilinear in (T, x): each update linearises it at
the prediction (an EKF step through ``filterpy``'s linear update, :meth:`linearised_measurement`)
and adds the dropped second-order variance ``var(T) var(r x)`` to R
(:meth:`bilinear_variance`). By default (``sensor_error_update='consider'``) every term is a
Schmidt *consider* state (:class:`ConsiderKalmanFilter`: carried in the covariance and its
correlations, never corrected). As EKF states the scale factors ran away (Ljung 1979), since a
common gain on every reading trades against the unknown sea force's amplitude; the cross-axis
terms converge ('estimate_misalignment': rescue platform, 60 s: 1 % misalignments to 2 % of
their value) but grow over-confident as a joint state-and-parameter EKF does, the more so the
longer the run and the more terms (wamv16, 12 of them: one at e^2/P 14 after 50 s; ensemble
NEES 56.0 of 48, 40 % of steps in band, against 51.4 and 91 % considered, for 3 % more heave
error; docs/estimator.md).

Noise: ``R`` holds the IMU white noise over its noise bandwidth and the quantisation step
``LSB^2 / 12`` (``imu_model.imu_covariance``), plus ``accel_model_std`` / ``gyro_model_std``
(default 0) for what a real IMU has beyond the model; the stroke row ``stroke_noise_std^2``.
A potentiometer reading at or beyond its range ``stroke_range`` is saturated and not fused
(like a missing one), and so is an IMU reading beyond its full scale
(``out_of_range_readings``). The linear rows cannot read a clip: an IMU reading at or beyond
SATURATION_FRACTION of full scale is fused as a bound (the reading is at least that: a
censored update, :meth:`_censored_update`), and its channel's next readings, the anti-alias
filter's output of the clipped element, are left out for the filter's settling time
(``saturated_readings``). The bias states start with the datasheet spread: turn-on bias plus
scale factor and misalignment acting on gravity.
Start-up (``initial``): 'rest' (a run from t = 0: at rest, the sea force zero as the sea ramps
in) or 'stationary' (the process model's stationary covariance, :meth:`stationary_covariance`).

The filter is ``filterpy.kalman.KalmanFilter``. A missing reading zeroes its row of H (zero
gain: exactly the update without it) and the step is a prediction for that part; the
covariance then grows as the process noise says. No rclpy here.
"""
import collections
import contextlib
import dataclasses
import math
import typing

import numpy as np
import scipy.linalg
import scipy.special
from filterpy.common import van_loan_discretization
from filterpy.kalman import KalmanFilter

from sealab_ros.core.errors import InputError, require_range
from sealab_ros.core.imu_model import imu_covariance, ImuModel, PRESETS

_SOURCE = 'StateFilter'
#: Longest step (s) the filter predicts over; longer gaps are a restart's business.
MAX_STEP = 10.0
#: Damping ratio of the wave-disturbance resonator (Fossen 2011, sec. 8.2.5: 0.05-0.1 for
#: swell; a broader 0.3 covers a JONSWAP sea and the impact records' harmonics).
DEFAULT_WAVE_DAMPING_RATIO = 0.3
#: Corner of the noise colouring the wave force, as a multiple of w0: the force is smooth over
#: a filter step (its increments are what the accelerometers see), which white noise into the
#: resonator would not be.
DEFAULT_COLOUR_RATIO = 3.0
#: Upper bound of the fitted colour ratio, and the accelerometer noise the fit assumes when
#: none is given (mems_16g at 200 Hz). The lower bound is 1 (the corner at the peak): below
#: it the likelihood of the force record alone prefers a smoother force than the filter can
#: live on (wamv16_survey fits 0.68, heave error 2.22 -> 2.65 mm; the regular Fridsma sea
#: runs to any floor, 0.1: 0.27 -> 1.32 mm).
COLOUR_RATIO_MAX = 200.0
DEFAULT_ACCEL_NOISE_STD = 0.005
#: Floor of sigma_d as an acceleration of each dof's own inertia (m/s^2 or rad/s^2): a dof
#: the sea does not reach still feels the end stops and the damping that changes under it.
DISTURBANCE_ACCEL_FLOOR = 0.5
#: Slowly varying force: std as a fraction of sigma_d and its time constant (s). Second-order
#: wave forces are an order below the first-order ones (Faltinsen 1990, ch. 5).
DRIFT_FRACTION = 0.1
DRIFT_TIME = 10.0
#: How the scale-factor/misalignment states are fused: 'consider' (Schmidt: all carried in the
#: covariance, never corrected; the default), 'estimate_misalignment' (the cross-axis terms
#: EKF-corrected, the scale factors considered) or 'estimate' (all EKF-corrected). See the
#: module docstring.
SENSOR_ERROR_UPDATES = ('consider', 'estimate_misalignment', 'estimate')
#: Seconds of a sea record simulated for the nonlinear sea-model fit (linear_model_residual):
#: the Welch window; a restarted estimator pays it again (0.7 s on the default scenario).
RESIDUAL_WINDOW = 20.0
#: Blocks of n states with dynamics: q, q', xi, d, eta, eta', e, e'.
MOTION_BLOCKS = 8
#: Start-up priors: 'rest' (the plant starts at rest at equilibrium and the sea ramps in, as a
#: run from t = 0 does: displacements to INITIAL_Q_STD, rates to INITIAL_V_STD, sea force
#: zero) or 'stationary' (anywhere in the sea: the process model's stationary covariance,
#: for a filter started mid-run).
INITIAL_PRIORS = ('rest', 'stationary')
INITIAL_Q_STD = 0.01
INITIAL_V_STD = 0.05
#: Least random-walk density of a bias state (units/sqrt(s)), so no bias is ever taken as known
#: for good (an 'ideal' IMU has none).
BIAS_WALK_FLOOR = 1e-7
#: Default reading errors beyond the IMU model's own (white noise over its bandwidth and
#: quantisation, in R; scale factor and misalignment, in the state; the anti-alias filter, in
#: H): none. Raise them for a real IMU whose errors the model does not describe.
DEFAULT_ACCEL_MODEL_STD = 0.0     # m/s^2
DEFAULT_GYRO_MODEL_STD = 0.0      # rad/s
#: Bounds of the fitted resonator damping ratio (sea_model_from_record) and the Welch window
#: (s) of the record's spectrum: 20 s resolve 0.05 rad/s, a zeta of ~0.02 at 1.5 rad/s.
ZETA_MIN = 0.02
ZETA_MAX = 1.0
#: Least zeta of the maximum-likelihood fit (sea_force_fit): a line a regular sea's record
#: cannot tell from a narrower one (200 s at 1.5 rad/s resolve ~0.003).
ZETA_FIT_MIN = 0.003
SPECTRUM_WINDOW = 20.0
AXES = ('x', 'y', 'z')
#: Noise density (per sqrt(s)) of the anti-alias states (antialias_states): none is physical,
#: a floor keeps P positive definite.
ANTIALIAS_STATE_NOISE = 1e-4
#: An IMU reading at or beyond SATURATION_FRACTION of its full scale is taken as clipped: the
#: linear filter fuses it as a bound (StateFilter._censored_update), and leaves out that
#: channel's readings for the anti-alias filter's settling time after (antialias_settling_s:
#: all but SATURATION_TAIL of its impulse response): the sensing element saturates before the
#: filter, so the filtered output of a clip can peak below full scale and carries it for some
#: samples. A clip is one-sided (a skid's slam is upward), so fused as linear it biases the
#: mean acceleration the filter integrates (sealab_cruise's skids clip 2.4 % of the time and
#: read 1-2 m/s^2 low on average), and left out it does too (the readings left are the low
#: ones). The unscented filter models the clip (state_ukf) and fuses them as they are.
SATURATION_FRACTION = 0.9
SATURATION_TAIL = 0.1
#: A clipped reading whose censored update would shrink the reading's variance by less than
#: this fraction tells nothing the prediction does not (its mean is past the clip already).
CENSORED_MIN_INFORMATION = 1e-6
#: A reading beyond full scale by more than round-off is none the IMU can give.
FULL_SCALE_TOLERANCE = 1.0 + 1e-9
#: Order of the anti-alias filter's moment expansion in the IMU rows (antialias_moments).
ANTIALIAS_ORDER = 2
#: Sanity bound of an estimate: a displacement (cabin heave, any heave dof, any stroke) or its
#: std beyond ABSURD_RANGE_FACTOR times the vessel's full stroke range (upper - lower stroke
#: limit: 0.3 m on the rescue catamaran, so 30 m) is no estimate but a diverged filter. A
#: linear model about equilibrium that fits the vessel at all is off by at most a few stroke
#: ranges (the end stops bound the strokes; the heaves follow a sea of some stroke ranges).
ABSURD_RANGE_FACTOR = 100.0
#: The bound (m) for a vessel without finite stroke limits.
ABSURD_DISPLACEMENT = 100.0
#: The bound on a roll or pitch estimate and its std (rad): ~57 deg, far past the small angles
#: of the model.
ABSURD_ANGLE = 1.0
#: A filter whose median NIS over the last DIVERGENCE_WINDOW seconds exceeds
#: DIVERGENCE_NIS_RATIO times its measurement rows has lost the vessel, sane-looking state or
#: not: a consistent one's median is about its rows (chi-square), and the median ignores a few
#: wild readings. The UKF on the 0.8 Hz impact sea went from ~7 to 1e5 as it diverged, its
#: heaves still inside ABSURD_RANGE_FACTOR.
DIVERGENCE_WINDOW = 1.0
DIVERGENCE_NIS_RATIO = 20.0
#: Decimals of the damping (N s/m) that key the cached F, Q, H.
DAMPING_KEY_DECIMALS = 3
#: The damping the model takes is the one told rounded to a grid of this many steps over each
#: damper's [c_min, c_max], through its nominal value (which, c_min and c_max stay exact). A
#: new damping rebuilds F, Q (van Loan) and H: 3-8 ms on 44-48 states, more than a 5 ms filter
#: step, and a continuous law or the damper's lag tells a new value every step. On the grid a
#: run visits a bounded set of values, which the cache keeps; the rounding is at most half a
#: step (rescue catamaran: 4.4 N s/m of 40-600), a force the disturbance floor covers many
#: times over (4.4 N s/m at 0.1 m/s against 0.5 m/s^2 of the platform's 43 kg).
DAMPING_LEVELS = 64
#: Matrices cached per model damping (F, Q, B and H, D: ~60 kB each); the least recently used
#: goes first.
MATRIX_CACHE_SIZE = 256


def group_delay_s(imu):
    """Low-frequency group delay (s) of an ImuModel's anti-alias filter (0 without one)."""
    if imu.antialias_sos is None:
        return 0.0
    from scipy import signal
    w, gd = signal.group_delay(signal.sos2tf(imu.antialias_sos), w=[1e-3], fs=imu.input_rate_hz)
    return float(gd[0]) / imu.input_rate_hz


def antialias_settling_s(imu, tail=None):
    """Time (s) after which an ImuModel's anti-alias filter has let through all but ``tail``
    (default SATURATION_TAIL) of its impulse response (absolute sum): how long a clipped
    sample stays in the readings (0 without a filter)."""
    if imu.antialias_sos is None:
        return 0.0
    tail = SATURATION_TAIL if tail is None else tail
    h = np.abs(_antialias_impulse_response(imu))
    left = 1.0 - np.cumsum(h) / h.sum()
    return float(np.argmax(left <= tail) + 1) / imu.input_rate_hz


def _antialias_impulse_response(imu):
    """An ImuModel's anti-alias filter's impulse response at its input rate, long enough to
    have decayed to round-off."""
    from scipy import signal
    length = int(max(4096, 40 * imu.input_rate_hz / imu.antialias_hz))
    impulse = np.zeros(length)
    impulse[0] = 1.0
    return signal.sosfilt(imu.antialias_sos, impulse)


def antialias_moments(imu, order=ANTIALIAS_ORDER):
    """Coefficients ``a_m`` (s^m) of an ImuModel's anti-alias filter as ``sum_m a_m s^m``.

    The low-frequency expansion of the discrete filter ``H(z) = sum_k h_k z^-k`` at
    ``z = exp(s T)`` is ``sum_m s^m sum_k h_k (-k T)^m / m!``: its impulse response's moments
    (``a_0`` the DC gain 1, ``-a_1`` the group delay). A reading then is
    ``sum_m a_m f^(m)(t)`` of the true signal ``f``. Order 2 leaves an error of order
    ``(w tau)^3`` (w the motion's frequency, tau the group delay). ``[1.]`` without a filter.
    """
    if imu.antialias_sos is None:
        return np.ones(1)
    h = _antialias_impulse_response(imu)
    lag = -np.arange(len(h)) / imu.input_rate_hz
    return np.array([float(np.sum(h * lag ** m)) / math.factorial(m)
                     for m in range(order + 1)])


def bias_walk_density(spec):
    """Random-walk density (units/sqrt(s)) matching a SensorSpec's in-run bias.

    A Gauss-Markov bias of std sigma and time constant tau drifts like a random walk of
    density ``sigma sqrt(2 / tau)`` over times short against tau; a random-walk bias is one.
    """
    if math.isinf(spec.bias_corr_time):
        density = spec.bias_random_walk
    else:
        density = spec.bias_instability_std * math.sqrt(2.0 / spec.bias_corr_time)
    return max(density, BIAS_WALK_FLOOR)


def _second_order_markov(A, value, rate, a):
    """Fill A for the critically damped second-order Gauss-Markov process ``x'' + 2 a x' +
    a^2 x = sqrt(4 a^3) sigma w`` (stationary std sigma) on the state blocks value, rate."""
    n = value.stop - value.start
    A[value, rate] = np.eye(n)
    A[rate, value] = -a * a * np.eye(n)
    A[rate, rate] = -2.0 * a * np.eye(n)


def _wave_force_chain(w0, zeta, wc):
    """(A, G) of the wave-force chain [xi, d, eta, eta'] on unit white noise (unit-variance
    eta): the resonator on the second-order coloured noise of StateFilter."""
    A = np.array([[0.0, 1.0, 0.0, 0.0], [-w0 * w0, -2.0 * zeta * w0, 1.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, -wc * wc, -2.0 * wc]])
    G = np.zeros((4, 4))
    G[3, 3] = math.sqrt(4.0 * wc ** 3)
    return A, G


def wave_force_covariance(w0, zeta, wc):
    """Stationary covariance of the wave-force chain [xi, d, eta, eta'] for unit-variance eta
    (the resonator on the second-order coloured noise of StateFilter)."""
    A, G = _wave_force_chain(w0, zeta, wc)
    return scipy.linalg.solve_continuous_lyapunov(A, -G @ G.T)


def _discrete_wave_force_chain(w0, zeta, wc, T):
    """(F, Q, unit) of the chain over a step T: Q for unit-variance eta, ``unit`` the std of
    d it gives (a force of std sigma takes Q (sigma / unit)^2)."""
    F, Q = van_loan_discretization(*_wave_force_chain(w0, zeta, wc), T)
    return F, 0.5 * (Q + Q.T), math.sqrt(wave_force_covariance(w0, zeta, wc)[1, 1])


def _less_mean_and_start(error, constant, closed, H):
    """``error`` less its least-squares part in the record's mean (``constant``: the error a
    unit constant in the record makes) and in the predictor's initial state (the free
    response ``H closed^k x0``): both concentrated out of a prediction-error criterion."""
    lam, V = np.linalg.eig(closed)
    free = np.real((lam[None, :] ** np.arange(len(error))[:, None] * (H @ V)[0])
                   @ np.linalg.inv(V))
    X = np.column_stack([constant, free])
    theta, *_ = np.linalg.lstsq(X, error, rcond=None)
    return error - X @ theta


class ConsiderKalmanFilter(KalmanFilter):
    """filterpy's KalmanFilter with a Schmidt "consider" update: the states ``consider`` are
    never corrected (their rows of the gain are zero), but their covariance and its
    correlation with the others are carried, so the estimate's covariance stays honest about
    them (Schmidt 1966; Tapley, Schutz and Born, *Statistical Orbit Determination*, 2004,
    sec. 6.8). For a weakly observable gain such as an IMU scale factor the EKF estimate is
    biased and can run away while its variance shrinks (Ljung 1979, IEEE TAC 24(1)); the
    consider update cannot. Joseph's form, as filterpy's own update, holds for any gain."""

    def __init__(self, dim_x, dim_z, consider=()):
        super().__init__(dim_x=dim_x, dim_z=dim_z)
        self.consider = np.asarray(consider, int)

    def update(self, z, R=None, H=None):
        if z is None or not len(self.consider):
            return super().update(z, R=R, H=H)
        self._log_likelihood = self._likelihood = self._mahalanobis = None
        R = self.R if R is None else R
        H = self.H if H is None else H
        z = np.asarray(z, float).reshape(self.dim_z, 1)
        self.y = z - H @ self.x
        PHT = self.P @ H.T
        self.S = H @ PHT + R
        self.SI = self.inv(self.S)
        self.K = PHT @ self.SI
        self.K[self.consider] = 0.0
        self.x = self.x + self.K @ self.y
        I_KH = self._I - self.K @ H
        self.P = I_KH @ self.P @ I_KH.T + self.K @ R @ self.K.T
        self.z = z.copy()
        self.x_post = self.x.copy()
        self.P_post = self.P.copy()


class StateFilter:
    """Kalman filter of a vessel's full state from its IMUs and stroke sensors.

    ``model``: VesselModel. ``dt``: nominal step (s, the control period). ``mounts``: the IMU
    sensor mounts fused (default every mount of the model). ``imu``: an ImuModel (or a preset
    name, built at 1 / dt) whose error model sets R and the bias priors. ``sea_force_std``
    (n,) and ``wave_frequency`` (rad/s) set the disturbance model (see
    :func:`disturbance_from_record`). ``stroke_range`` (lo, hi) of the potentiometers (m, default
    the model's stroke limits widened by 20 %, or unbounded). ``damping_levels``: steps of the
    damping grid per damper (:meth:`on_damping_grid`; 0: every damping told taken exactly).
    """

    #: Its IMU rows are linear and cannot read a clip: a clipped reading is fused as a bound,
    #: the readings after it left out (SATURATION_FRACTION).
    rejects_saturation = True

    def __init__(self, model, dt, sea_force_std, wave_frequency, mounts=None, imu='mems_16g',
                 stroke_noise_std=0.001, stroke_range=None,
                 wave_damping_ratio=DEFAULT_WAVE_DAMPING_RATIO,
                 accel_model_std=DEFAULT_ACCEL_MODEL_STD, gyro_model_std=DEFAULT_GYRO_MODEL_STD,
                 compensate_delay=True, colour_ratio=DEFAULT_COLOUR_RATIO, initial='rest',
                 sensor_error_states=True, disturbance_floor=DISTURBANCE_ACCEL_FLOOR,
                 sensor_error_update='consider', damping_levels=DAMPING_LEVELS,
                 antialias_states=False, antialias_noise=True):
        self.model = model
        n = model.n
        self.n = n
        self.dt = require_range(_SOURCE, 'dt', dt, low=0.0, low_inclusive=False, high=MAX_STEP,
                                unit='s')
        self.gravity = model.gravity
        mounts = list(model.mount_names if mounts is None else mounts)
        for mount in mounts:
            if mount not in model.mounts:
                raise InputError(_SOURCE, 'mounts', mount,
                                 f'must be sensor mounts of {model.name}: '
                                 f'{", ".join(model.mount_names) or "(none)"}')
        self.mounts = mounts
        if isinstance(imu, str):
            if imu not in PRESETS:
                raise InputError(_SOURCE, 'imu', imu, f'must be an ImuModel or one of '
                                 f'{sorted(PRESETS)}')
            rate = 1.0 / self.dt
            imu = ImuModel.preset(imu, input_rate_hz=rate, output_rate_hz=rate, seed=0)
        if not isinstance(imu, ImuModel):
            raise InputError(_SOURCE, 'imu', type(imu).__name__, 'must be an ImuModel or a '
                             'preset name')
        self.sea_force_std = np.asarray(sea_force_std, float).reshape(-1)
        if self.sea_force_std.shape != (n,) or not np.all(np.isfinite(self.sea_force_std)) \
                or np.any(self.sea_force_std < 0):
            raise InputError(_SOURCE, 'sea_force_std', sea_force_std,
                             f'must be {n} finite values >= 0 (N or N m), one per dof '
                             f'{model.dof_labels}')
        self.wave_frequency = require_range(_SOURCE, 'wave_frequency', wave_frequency, low=0.0,
                                            low_inclusive=False, unit='rad/s')
        self.wave_damping_ratio = require_range(_SOURCE, 'wave_damping_ratio',
                                                wave_damping_ratio, low=0.0,
                                                low_inclusive=False, high=2.0)
        self.stroke_noise_std = max(require_range(_SOURCE, 'stroke_noise_std', stroke_noise_std,
                                                  low=0.0, unit='m'), 1e-6)
        if stroke_range is None:
            lo = np.where(np.isfinite(model.sus_lower_limit), 1.2 * model.sus_lower_limit,
                          -np.inf)
            hi = np.where(np.isfinite(model.sus_upper_limit), 1.2 * model.sus_upper_limit,
                          np.inf)
        else:
            lo, hi = (np.broadcast_to(np.asarray(v, float), (model.n_suspensions,))
                      for v in stroke_range)
            if np.any(~(lo < hi)):
                raise InputError(_SOURCE, 'stroke_range', stroke_range,
                                 'must be (low, high) with low < high (m)')
        self.stroke_low, self.stroke_high = lo.copy(), hi.copy()
        self.accel_model_std = require_range(_SOURCE, 'accel_model_std', accel_model_std,
                                             low=0.0, unit='m/s^2')
        self.gyro_model_std = require_range(_SOURCE, 'gyro_model_std', gyro_model_std,
                                            low=0.0, unit='rad/s')
        self.imu = imu
        self.sensor_error_states = bool(sensor_error_states)
        if initial not in INITIAL_PRIORS:
            raise InputError(_SOURCE, 'initial', initial, f'must be one of {INITIAL_PRIORS}')
        self.initial = initial
        self.colour_ratio = require_range(_SOURCE, 'colour_ratio', colour_ratio, low=0.0,
                                          low_inclusive=False)
        if sensor_error_update not in SENSOR_ERROR_UPDATES:
            raise InputError(_SOURCE, 'sensor_error_update', sensor_error_update,
                             f'must be one of {SENSOR_ERROR_UPDATES}')
        self.sensor_error_update = sensor_error_update
        self.disturbance_floor = require_range(_SOURCE, 'disturbance_floor', disturbance_floor,
                                               low=0.0, unit='m/s^2')
        self._unit_force_std, self._eta_per_force = self._resonator_gain()
        self.delay = group_delay_s(imu) if compensate_delay else 0.0
        self.antialias = antialias_moments(imu) if compensate_delay else np.ones(1)
        self.antialias_states = bool(antialias_states) and bool(compensate_delay)
        if antialias_noise not in (True, False, 'state'):
            raise InputError(_SOURCE, 'antialias_noise', antialias_noise,
                             "must be True, False or 'state'")
        self.antialias_noise = antialias_noise
        self._motion_cache = None
        self._build_channels()
        self._imu_channels = [(mount, axis, 0 if k < self.n_accel_bias else 1) for k, (
            mount, axis) in enumerate(self.accel_channels + self.gyro_channels)]
        #: Full scale of each IMU row (m/s^2, rad/s): a reading beyond it is none this IMU can
        #: give (not fused, out_of_range_readings); inf fuses whatever comes.
        self.full_scale = np.array([imu.accel_spec.full_scale] * len(self.accel_channels)
                                   + [imu.gyro_spec.full_scale] * len(self.gyro_channels))
        self.saturation_hold = antialias_settling_s(imu) if self.rejects_saturation else 0.0
        #: Counts kept over resets, for diagnostics: IMU readings fused as clipped (censored,
        #: SATURATION_FRACTION) or left out within the anti-alias filter's settling time
        #: after a clip; and readings beyond the full scale, left out.
        self.saturated_readings = 0
        self.out_of_range_readings = 0
        #: potentiometer readings at or beyond ``stroke_range`` (saturated: not fused).
        self.stroke_out_of_range_readings = 0
        self._c_nominal = model.sus_c.copy()
        span = model.sus_c_max - model.sus_c_min
        levels = require_range(_SOURCE, 'damping_levels', damping_levels, low=0.0)
        if levels != int(levels):
            raise InputError(_SOURCE, 'damping_levels', damping_levels,
                             'must be a whole number of grid steps (0: every value exact)')
        self.damping_levels = int(levels)
        self._damping_step = np.where(np.isfinite(span) & (span > 0.0) & (levels > 0),
                                      span / max(levels, 1), 0.0)
        self.damping = self._c_nominal.copy()
        self.model_damping = self._c_nominal.copy()
        self._transition_cache = collections.OrderedDict()
        self._measurement_cache = collections.OrderedDict()
        self.matrix_builds = 0
        self.kf = None
        self.t = None
        self.steps = 0
        self.reset()

    # -- layout ------------------------------------------------------------------------------

    def _build_channels(self):
        m, n = self.model, self.n
        self.accel_channels = []   # (mount, axis index)
        self.gyro_channels = []
        for mount in self.mounts:
            kin = m.mounts[mount]
            accel_rows = (kin.surge_q, kin.sway_q, kin.vertical_q)
            tilt_rows = (kin.pitch_q, kin.roll_q, np.zeros(n))
            for axis in range(3):
                if np.any(accel_rows[axis]) or np.any(tilt_rows[axis]):
                    self.accel_channels.append((mount, axis))
            for axis, row in enumerate((kin.roll_q, kin.pitch_q)):
                if np.any(row):
                    self.gyro_channels.append((mount, axis))
        self.n_accel_bias = len(self.accel_channels)
        self.n_gyro_bias = len(self.gyro_channels)
        # Scale-factor and misalignment entries T[a, j] = ((I + diag(s)) (I + M) - I)[a, j]
        # of each IMU, for every used axis a and every axis j of the same mount that sees
        # motion (an axis without motion adds nothing to another's reading).
        # Without them (sensor_error_states=False) they are left out, as before.
        use = self.sensor_error_states
        self.accel_sensor_terms = [(mount, a, j) for mount, a in self.accel_channels
                                   for other, j in self.accel_channels if other == mount and use]
        self.gyro_sensor_terms = [(mount, a, j) for mount, a in self.gyro_channels
                                  for other, j in self.gyro_channels if other == mount and use]
        n_bias = self.n_accel_bias + self.n_gyro_bias
        dyn = MOTION_BLOCKS * n   # the states with dynamics (the rest are sensor errors)
        self.dim_x = (dyn + n_bias + len(self.accel_sensor_terms)
                      + len(self.gyro_sensor_terms))
        self.n_strokes = m.n_suspensions
        self.dim_z = self.n_accel_bias + self.n_gyro_bias + self.n_strokes
        self.n_motion = dyn
        self.slice_q = slice(0, n)
        self.slice_v = slice(n, 2 * n)
        self.slice_d_int = slice(2 * n, 3 * n)
        self.slice_d = slice(3 * n, 4 * n)
        self.slice_eta = slice(4 * n, 5 * n)
        self.slice_eta_rate = slice(5 * n, 6 * n)
        self.slice_e = slice(6 * n, 7 * n)
        self.slice_e_rate = slice(7 * n, 8 * n)
        self.slice_accel_bias = slice(dyn, dyn + self.n_accel_bias)
        self.slice_gyro_bias = slice(dyn + self.n_accel_bias, dyn + n_bias)
        self.slice_accel_sensor = slice(dyn + n_bias,
                                        dyn + n_bias + len(self.accel_sensor_terms))
        self.slice_gyro_sensor = slice(self.slice_accel_sensor.stop, self.dim_x)
        # Index arrays of the sensor-error terms: reading row, source row, state column.
        accel_row = {ch: k for k, ch in enumerate(self.accel_channels)}
        gyro_row = {ch: self.n_accel_bias + k for k, ch in enumerate(self.gyro_channels)}
        self._term_row = np.array(
            [accel_row[(mt, a)] for mt, a, _ in self.accel_sensor_terms]
            + [gyro_row[(mt, a)] for mt, a, _ in self.gyro_sensor_terms], int)
        self._term_source = np.array(
            [accel_row[(mt, j)] for mt, _, j in self.accel_sensor_terms]
            + [gyro_row[(mt, j)] for mt, _, j in self.gyro_sensor_terms], int)
        self._term_col = np.arange(self.slice_accel_sensor.start, self.dim_x)
        names = ([f'q:{d}' for d in m.dof_labels] + [f'v:{d}' for d in m.dof_labels]
                 + [f'xi:{d}' for d in m.dof_labels] + [f'd:{d}' for d in m.dof_labels]
                 + [f'eta:{d}' for d in m.dof_labels] + [f'eta_rate:{d}' for d in m.dof_labels]
                 + [f'e:{d}' for d in m.dof_labels] + [f'e_rate:{d}' for d in m.dof_labels]
                 + [f'b_acc:{mt}.{AXES[a]}' for mt, a in self.accel_channels]
                 + [f'b_gyro:{mt}.{AXES[a]}' for mt, a in self.gyro_channels]
                 + [f'T_acc:{mt}.{AXES[a]}{AXES[j]}' for mt, a, j in self.accel_sensor_terms]
                 + [f'T_gyro:{mt}.{AXES[a]}{AXES[j]}' for mt, a, j in self.gyro_sensor_terms])
        self.state_names = tuple(names)
        self.measurement_names = tuple(
            [f'f:{mt}.{AXES[a]}' for mt, a in self.accel_channels]
            + [f'w:{mt}.{AXES[a]}' for mt, a in self.gyro_channels]
            + [f's:{s}' for s in m.suspension_names])

        # Noise of the readings from the IMU error model.
        cov = imu_covariance(self.imu)
        accel_var = np.diag(np.asarray(cov.linear_acceleration, float).reshape(3, 3)) \
            + self.accel_model_std ** 2
        gyro_var = np.diag(np.asarray(cov.angular_velocity, float).reshape(3, 3)) \
            + self.gyro_model_std ** 2
        self.R = np.diag(np.concatenate([
            [accel_var[a] for _, a in self.accel_channels],
            [gyro_var[a] for _, a in self.gyro_channels],
            np.full(self.n_strokes, self.stroke_noise_std ** 2)]))

        accel, gyro = self.imu.accel_spec, self.imu.gyro_spec
        g = self.gravity
        # Offset of a level IMU at rest per axis: turn-on bias, fixed bias, misalignment of g on
        # x and y, scale factor of g on z (1-sigma each, added in quadrature).
        self.accel_bias_std = np.array([
            math.sqrt(accel.turn_on_bias_std ** 2 + accel.bias[a] ** 2
                      + (accel.misalignment_std ** 2 if a < 2 else
                         accel.scale_factor_std ** 2) * g * g
                      + accel.bias_instability_std ** 2)
            for _, a in self.accel_channels])
        self.accel_bias_walk = bias_walk_density(accel)
        self.gyro_bias_walk = bias_walk_density(gyro)
        self.gyro_bias_std = np.array([
            math.sqrt(gyro.turn_on_bias_std ** 2 + gyro.bias[a] ** 2
                      + gyro.bias_instability_std ** 2)
            for _, a in self.gyro_channels])
        # Sensor-error terms: scale factor on the diagonal, misalignment off it (the draws'
        # std plus the preset's fixed value; (1 + s) M ~ M to first order).
        self.accel_term_std = np.array([self._term_std(accel, a, j)
                                        for _, a, j in self.accel_sensor_terms])
        self.gyro_term_std = np.array([self._term_std(gyro, a, j)
                                       for _, a, j in self.gyro_sensor_terms])
        self._build_antialias()
        n_noise = self.n_imu_rows if self.antialias_states and \
            self.antialias_noise == 'state' else 0
        n_aa = self.n_imu_rows * self.aa_order + n_noise
        self.slice_aa = slice(self.n_motion, self.n_motion + n_aa - n_noise)
        self.slice_aa_noise = slice(self.slice_aa.stop, self.slice_aa.stop + n_noise)
        if n_aa:
            for name in ('slice_accel_bias', 'slice_gyro_bias', 'slice_accel_sensor',
                         'slice_gyro_sensor'):
                old = getattr(self, name)
                setattr(self, name, slice(old.start + n_aa, old.stop + n_aa))
            self._term_col = self._term_col + n_aa
            channels = [f'{mt}.{AXES[a]}' for mt, a in self.accel_channels] + [
                f'{mt}.w{AXES[a]}' for mt, a in self.gyro_channels]
            names = list(self.state_names)
            self.state_names = tuple(
                names[:self.n_motion]
                + [f'aa{k}:{ch}' for ch in channels for k in range(self.aa_order)]
                + [f'aa_noise:{ch}' for ch in channels][:n_noise]
                + names[self.n_motion:])
            self.n_motion += n_aa
            self.dim_x += n_aa

    def _build_antialias(self):
        """The IMU's anti-alias filter as a discrete state-space model at the filter step
        (``antialias_states``; otherwise its moment expansion in the IMU rows).

        Each IMU channel reads ``y = C s + D v`` with ``s' = A s + B v`` per sample, where
        ``v`` is the sensing element's output before the filter: the specific force through
        scale factor and misalignment, plus bias (the IMU model's chain, ``imu_model``; the
        unscented filter clips it to the full scale as well). With ``antialias_noise`` the
        sensor's white noise, which enters before the filter, is carried in the states
        (process noise ``B B' N^2 fs/2`` per sample) and R keeps only its direct part
        ``D^2 N^2 fs/2``: the filter sees the noise coloured as the IMU puts it out.
        """
        self.n_imu_rows = len(self.accel_channels) + len(self.gyro_channels)
        sos = self.imu.antialias_sos
        if not self.antialias_states or sos is None:
            self.antialias_states = False
            self.aa_order = 0
            return
        from scipy import signal
        if abs(self.imu.input_rate_hz * self.dt - 1.0) > 1e-9:
            raise InputError(_SOURCE, 'imu', f'{self.imu.input_rate_hz:g} Hz',
                             f'must sample at the filter rate {1.0 / self.dt:g} Hz for '
                             'anti-alias states (or antialias_states=False)')
        A, B, C, D = signal.zpk2ss(*signal.sos2zpk(sos))
        self.aa_order = A.shape[0]
        self.aa_A, self.aa_B = A, B[:, 0]
        self.aa_C, self.aa_D = C[0], float(D[0, 0])
        # Steady state of the filter for a constant input (its start, as the IMU model's).
        self.aa_steady = np.linalg.solve(np.eye(self.aa_order) - A, B[:, 0])
        # The undelayed rows: the filter is in the states, not in the expansion.
        self.antialias = np.ones(1)
        self.delay = 0.0
        g = self.gravity
        self._aa_offset = np.array([g if a == 2 else 0.0 for _, a in self.accel_channels]
                                   + [0.0] * len(self.gyro_channels))
        self._aa_full_scale = np.array(
            [self.imu.accel_spec.full_scale] * len(self.accel_channels)
            + [self.imu.gyro_spec.full_scale] * len(self.gyro_channels))
        self._aa_noise_var = np.zeros(self.n_imu_rows)
        self._aa_noise_cov = np.zeros((self.aa_order, self.aa_order))
        if self.antialias_noise:
            density = np.array(
                [self.imu.accel_spec.noise_density] * len(self.accel_channels)
                + [self.imu.gyro_spec.noise_density] * len(self.gyro_channels))
            self._aa_noise_var = density ** 2 / (2.0 * self.dt)
            self._aa_noise_cov = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
            in_states = self._aa_noise_var * float(self.aa_C @ self._aa_noise_cov @ self.aa_C)
            k = np.arange(self.n_imu_rows)
            R = self.R.copy()
            if self.antialias_noise == 'state':
                # Each sample's noise is a state of its own: it reaches the reading through D
                # and the next filter state through B, the same draw (no correlated noise
                # left out). R keeps what is left: quantisation and the model allowance.
                R[k, k] = np.maximum(R[k, k] - in_states - self.aa_D ** 2 * self._aa_noise_var,
                                     1e-3 * self.aa_D ** 2 * self._aa_noise_var)
            else:
                R[k, k] = np.maximum(R[k, k] - in_states, self.aa_D ** 2 * self._aa_noise_var)
            self.R = R

    def _imu_samples(self, dt):
        """IMU samples in a step of dt (the IMU samples at the filter rate; at least one)."""
        return max(1, int(round(dt / self.dt)))

    def _antialias_start_noise(self):
        """Covariance of the filtered sensor noise in the anti-alias states (stationary)."""
        return np.kron(np.diag(self._aa_noise_var), self._aa_noise_cov)

    def _antialias_noise_block(self, dt):
        """Process noise of the anti-alias states over dt: the sensor noise of each sample."""
        BB = np.outer(self.aa_B, self.aa_B)
        block = np.zeros_like(BB)
        power = np.eye(self.aa_order)
        for _ in range(self._imu_samples(dt)):
            block += power @ BB @ power.T
            power = self.aa_A @ power
        return np.kron(np.diag(self._aa_noise_var), block)

    @staticmethod
    def _term_std(spec, a, j):
        """Prior std of T[a, j] = ((I + diag(s)) (I + M) - I)[a, j] of a SensorSpec."""
        if a == j:
            return math.hypot(spec.scale_factor_std, spec.scale_factor[a])
        return math.hypot(spec.misalignment_std, spec.misalignment[a][j])

    # -- matrices ----------------------------------------------------------------------------

    def _resonator_gain(self):
        """(std of d, std of eta) for unit-std eta: the stationary Lyapunov solution."""
        X = wave_force_covariance(self.wave_frequency, self.wave_damping_ratio,
                                  self.colour_ratio * self.wave_frequency)
        return math.sqrt(X[1, 1]), 1.0 / math.sqrt(X[1, 1])

    def damping_matrix(self, c):
        """C with the suspension damping at c instead of nominal."""
        m = self.model
        return m.C + m.sus_G.T @ ((np.asarray(c, float) - self._c_nominal)[:, None] * m.sus_G)

    def continuous_matrices(self, c=None):
        """(A, G) of ``x' = A x + G w`` (w unit white noise) for damper coefficients c."""
        m, n = self.model, self.n
        C = self.damping_matrix(self.model_damping if c is None else c)
        w0, zeta = self.wave_frequency, self.wave_damping_ratio
        A = np.zeros((self.dim_x, self.dim_x))
        sq, sv, sxi, sd = self.slice_q, self.slice_v, self.slice_d_int, self.slice_d
        A[sq, sv] = np.eye(n)
        A[sv, sq] = -m.M_inv @ m.K
        A[sv, sv] = -m.M_inv @ C
        A[sv, sd] = m.M_inv
        A[sv, self.slice_e] = m.M_inv
        # Wave force: d = x2 of the resonator x1' = x2, x2' = -w0^2 x1 - 2 zeta w0 x2 + eta,
        # eta the output of a critically damped second-order low-pass at wc on white noise
        # (so d is smooth over a step, as a sea force is; see the module docstring).
        wc = self.colour_ratio * w0
        A[sxi, sd] = np.eye(n)
        A[sd, sxi] = -w0 * w0 * np.eye(n)
        A[sd, sd] = -2.0 * zeta * w0 * np.eye(n)
        A[sd, self.slice_eta] = np.eye(n)
        _second_order_markov(A, self.slice_eta, self.slice_eta_rate, wc)
        # The drift as a smooth second-order process with the first-order one's variance and
        # zero-frequency density (corner 2 / T_e): the same slow offset, no white jerk.
        _second_order_markov(A, self.slice_e, self.slice_e_rate, 2.0 / DRIFT_TIME)
        sigma = np.maximum(self.sea_force_std, self.disturbance_floor * np.diag(m.M))
        G = np.zeros((self.dim_x, self.dim_x))
        G[self.slice_eta_rate, self.slice_eta_rate] = np.diag(
            math.sqrt(4.0 * wc ** 3) * sigma / self._unit_force_std)
        G[self.slice_e_rate, self.slice_e_rate] = np.diag(
            math.sqrt(4.0 * (2.0 / DRIFT_TIME) ** 3) * DRIFT_FRACTION * sigma)
        G[self.slice_accel_bias, self.slice_accel_bias] = self.accel_bias_walk * np.eye(
            self.n_accel_bias)
        G[self.slice_gyro_bias, self.slice_gyro_bias] = self.gyro_bias_walk * np.eye(
            self.n_gyro_bias)
        if self.antialias_states:
            # Set per sample by the transition; a decay keeps the Lyapunov prior defined and
            # a noise floor keeps P definite.
            block = slice(self.slice_aa.start, self.slice_aa_noise.stop)
            k = block.stop - block.start
            A[block, block] = -np.eye(k) / self.dt
            G[block, block] = ANTIALIAS_STATE_NOISE * np.eye(k)
        return A, G, C, sigma

    def _damping_key(self):
        return tuple(np.round(self.model_damping, DAMPING_KEY_DECIMALS).tolist())

    def _cached(self, cache, key, build):
        """cache[key], built by build() if absent (least recently used dropped)."""
        value = cache.get(key)
        if value is None:
            value = build()
            self.matrix_builds += 1
            cache[key] = value
            if len(cache) > MATRIX_CACHE_SIZE:
                cache.popitem(last=False)
        else:
            cache.move_to_end(key)
        return value

    def on_damping_grid(self, c):
        """c (N s/m, clipped to [c_min, c_max]) rounded to the model's damping grid
        (DAMPING_LEVELS steps through the nominal value; c_min and c_max exact)."""
        m = self.model
        c = np.clip(np.asarray(c, float), m.sus_c_min, m.sus_c_max)
        step = self._damping_step
        with np.errstate(invalid='ignore', divide='ignore'):
            levels = np.where(step > 0.0, np.round((c - self._c_nominal) / step), 0.0)
        grid = np.clip(self._c_nominal + levels * step, m.sus_c_min, m.sus_c_max)
        grid = np.where(c - m.sus_c_min < 0.5 * step, m.sus_c_min, grid)
        grid = np.where(m.sus_c_max - c < 0.5 * step, m.sus_c_max, grid)
        return np.where(step > 0.0, grid, c)

    def transition(self, dt):
        """(F, Q, B) for a step of dt seconds at the damping in force (cached per dt, damping).

        ``F = expm(A T)`` and ``Q`` by van Loan, ``A`` with ``C(c)`` of the damping set by
        :meth:`set_damping`; ``B`` maps a generalised force held over the step (zero-order
        hold) into the state, ``B = int_0^T expm(A s) ds [0; M^-1; 0]`` (``expm`` of the
        augmented matrix ``[[A, Bc], [0, 0]] T``).
        """
        def build():
            A, G, _, _ = self.continuous_matrices()
            F, Q, blocks = block_van_loan(A, G, dt)
            # B within the block of the rates: the force enters q' only, and the states of
            # the other blocks do not see q'.
            rows = np.flatnonzero(blocks == blocks[self.slice_v.start])
            rates = np.searchsorted(rows, np.arange(self.slice_v.start, self.slice_v.stop))
            k = len(rows)
            aug = np.zeros((k + self.n, k + self.n))
            aug[:k, :k] = A[np.ix_(rows, rows)]
            aug[rates, k:] = self.model.M_inv
            B = np.zeros((self.dim_x, self.n))
            B[rows] = scipy.linalg.expm(aug * dt)[:k, k:]
            if self.antialias_states:
                # s after the step's samples (its input rows are added per step: they hold
                # the estimate's sensor-error terms, see _antialias_transition).
                aa = self.slice_aa
                periods = self._imu_samples(dt)
                F[aa, :] = 0.0
                F[aa, aa] = np.kron(np.eye(self.n_imu_rows),
                                    np.linalg.matrix_power(self.aa_A, periods))
                B[aa] = 0.0
                if self.antialias_noise == 'state':
                    noise = self.slice_aa_noise
                    F[noise, :] = 0.0
                    B[noise] = 0.0
                    Q[noise, :] = Q[:, noise] = 0.0
                    Q[noise, noise] = np.diag(self._aa_noise_var)
                    # The state's noise sample enters s; those of further samples in the step
                    # (a missed stamp) as process noise.
                    last = np.linalg.matrix_power(self.aa_A, periods - 1) @ self.aa_B
                    for c in range(self.n_imu_rows):
                        F[aa.start + c * self.aa_order:aa.start + (c + 1) * self.aa_order,
                          noise.start + c] = last
                    if periods > 1:
                        Q[aa, aa] += self._antialias_noise_block((periods - 1) * self.dt)
                elif self.antialias_noise:
                    Q[aa, aa] += self._antialias_noise_block(dt)
            return F, 0.5 * (Q + Q.T), B
        return self._cached(self._transition_cache,
                            (round(float(dt), 12), self._damping_key()), build)

    def measurement_matrix(self):
        """(H (dim_z x dim_x), D (dim_z x n)) at the damping in force, sensor-error terms at 0.

        A reading is ``H x`` (the damping set by :meth:`set_damping` is in the accelerations
        of ``H`` and, through the anti-alias terms, in the rates). Each IMU row is the
        undelayed reading row ``r`` passed through the anti-alias filter's moment expansion
        ``r (a0 I + a1 A + a2 A^2)`` (:func:`antialias_moments`). The scale-factor and
        misalignment columns depend on the state and are filled per step
        (:meth:`linearised_measurement`). ``D`` maps a generalised force outside the state
        (none is fused: for the record) into the readings.
        """
        m, n = self.model, self.n
        A, _, _, _ = self.continuous_matrices()
        accel_of_x = A[self.slice_v, :]            # q'' as a row map of x
        H = np.zeros((self.dim_z, self.dim_x))
        D = np.zeros((self.dim_z, n))
        g = self.gravity
        # sum_m a_m A^m: the reading's filter as a polynomial in d/dt of the model's state.
        delay_map = np.zeros((self.dim_x, self.dim_x))
        power = np.eye(self.dim_x)
        for a_m in self.antialias:
            delay_map += a_m * power
            power = power @ A
        row = 0
        for k, (mount, axis) in enumerate(self.accel_channels):
            kin = m.mounts[mount]
            kin_row = (kin.surge_q, kin.sway_q, kin.vertical_q)[axis]
            tilt = (-g * kin.pitch_q, g * kin.roll_q, np.zeros(n))[axis]
            r = kin_row @ accel_of_x
            r[self.slice_q] += tilt
            H[row] = r @ delay_map
            H[row, self.slice_accel_bias.start + k] = 1.0
            D[row] = kin_row @ m.M_inv
            row += 1
        for k, (mount, axis) in enumerate(self.gyro_channels):
            kin = m.mounts[mount]
            rate_row = (kin.roll_q, kin.pitch_q)[axis]
            r = np.zeros(self.dim_x)
            r[self.slice_v] = rate_row
            H[row] = r @ delay_map
            H[row, self.slice_gyro_bias.start + k] = 1.0
            D[row] = self.antialias[1] * (rate_row @ m.M_inv) if len(self.antialias) > 1 \
                else 0.0
            row += 1
        H[row:, self.slice_q] = m.sus_G
        return H, D

    def motion_rows(self, H):
        """The IMU rows of H without bias and sensor-error columns: the motion they read."""
        rows = H[:self.n_accel_bias + self.n_gyro_bias].copy()
        rows[:, self.slice_accel_bias.start:] = 0.0
        return rows

    def _motion_rows(self):
        """motion_rows of the measurement matrix in force, kept while that matrix is."""
        H_base, _ = self._measurement()
        motion = self._motion_cache
        if motion is None or motion[0] is not H_base:
            motion = self._motion_cache = (H_base, self.motion_rows(H_base))
        return motion[1]

    def bilinear_variance(self, P):
        """(dim_z,) the readings' variance the linearisation drops: ``sum_j var(T_aj)
        var(r_j x)`` per IMU row (the product of two uncertain factors, second-order EKF;
        Gelb 1974, sec. 6.1). Large at start-up, when neither the motion nor T is known."""
        extra = np.zeros(self.dim_z)
        if not len(self._term_col):
            return extra
        rows = self._motion_rows()[self._term_source]
        motion_var = np.einsum('ij,jk,ik->i', rows, P, rows)
        np.add.at(extra, self._term_row, P[self._term_col, self._term_col] * motion_var)
        return extra

    def linearised_measurement(self, x):
        """(H, z_offset) of the readings linearised at x (an EKF step for the sensor errors).

        With the scale-factor and misalignment entries ``T`` the IMU row ``a`` reads
        ``h_a(x) = r_a x + sum_j T_aj r_j x + b_a`` (bilinear). Its Jacobian at ``x`` has
        ``r_j x`` in the ``T_aj`` column and ``r_a + sum_j T_aj r_j`` on the motion states;
        ``h(x) = J x - sum_j T_aj r_j x``, so the innovation ``z - h(x)`` is
        ``(z + z_offset) - J x`` with ``z_offset = sum_j T_aj r_j x`` (Gelb 1974, sec. 6.1).
        """
        H_base, _ = self._measurement()
        rows = self._motion_rows()
        H = H_base.copy()
        if not len(self._term_col):
            return H, np.zeros(self.dim_z)
        read = rows @ x
        terms = x[self._term_col]
        H[self._term_row, self._term_col] = read[self._term_source]
        np.add.at(H, self._term_row, terms[:, None] * rows[self._term_source])
        offset = np.zeros(self.dim_z)
        np.add.at(offset, self._term_row, terms * read[self._term_source])
        return H, offset

    def _measurement(self):
        """measurement_matrix() at the damping in force, cached per damping."""
        return self._cached(self._measurement_cache, self._damping_key(),
                            self.measurement_matrix)

    def damping_force(self, x=None):
        """``Q_c = -G^T diag(c - c_nom) G q'`` at state x (default the estimate): the force of the
        damping away from nominal (for :meth:`acceleration`; the filter has it in ``C(c)``)."""
        x = self.state_vector if x is None else x
        m = self.model
        return -m.sus_G.T @ ((self.damping - self._c_nominal) * (m.sus_G @ x[self.slice_v]))

    def acceleration(self, x=None):
        """q'' of the filter's model at state x (default the estimate)."""
        x = self.state_vector if x is None else x
        m = self.model
        q, v = x[self.slice_q], x[self.slice_v]
        force = x[self.slice_d] + x[self.slice_e] + self.damping_force(x)
        return m.M_inv @ (force - m.K @ q - m.C @ v)

    # -- filter ------------------------------------------------------------------------------

    def stationary_covariance(self):
        """Covariance of ``[q, q', xi, d, eta, e]`` in the sea the filter is built for.

        The process model's dynamic part is stable (damped vessel modes, resonators, drift),
        so ``x' = A x + G w`` has a stationary covariance, the solution of the Lyapunov
        equation ``A X + X A^T + G G^T = 0`` (Gelb 1974, sec. 4.4). It is what the filter
        knows of the motion before any reading: the start-up prior.
        """
        A, G, _, _ = self.continuous_matrices()
        dyn = slice(0, self.n_motion)
        X = scipy.linalg.solve_continuous_lyapunov(A[dyn, dyn], -G[dyn] @ G[dyn].T)
        return 0.5 * (X + X.T)

    def prior_covariance(self):
        """Start-up covariance: the motion at rest or stationary (``initial``), the
        datasheet spread of the biases and of the sensor-error terms, and their correlation:
        a level IMU reads ``T_az g`` on axis ``a`` as bias, so ``cov(b_a, T_az) = g var(T_az)``.
        """
        P = np.zeros((self.dim_x, self.dim_x))
        stationary = self.stationary_covariance()
        if self.initial == 'rest':
            # At rest at equilibrium with the sea ramping in: the displacements and rates to
            # INITIAL_Q_STD and INITIAL_V_STD, the sea and drift states at zero with the
            # spread one step of process noise gives them. A sea force taken as already
            # stationary at t = 0 splits the first readings' offset (the accelerometer biases,
            # 0.2 m/s^2 on mems_16g) between bias and acceleration, and the acceleration
            # share integrates into the absolute heave.
            _, Q, _ = self.transition(self.dt)
            stationary = Q[:self.n_motion, :self.n_motion].copy()
            stationary[:2 * self.n, :] = stationary[:, :2 * self.n] = 0.0
            idx = np.arange(2 * self.n)
            stationary[idx, idx] = np.r_[np.full(self.n, INITIAL_Q_STD ** 2),
                                         np.full(self.n, INITIAL_V_STD ** 2)]
        P[:self.n_motion, :self.n_motion] = stationary
        bias = np.concatenate([self.accel_bias_std, self.gyro_bias_std])
        biases = slice(self.slice_accel_bias.start, self.slice_gyro_bias.stop)
        P[biases, biases] = np.diag(bias ** 2)
        terms = np.concatenate([self.accel_term_std, self.gyro_term_std]) ** 2
        P[self._term_col, self._term_col] = terms
        for k, (mount, a, j) in enumerate(self.accel_sensor_terms):
            if j == 2:
                row = self.slice_accel_bias.start + self.accel_channels.index((mount, a))
                col = self.slice_accel_sensor.start + k
                P[row, col] = P[col, row] = self.gravity * terms[k]
        return P

    def restart(self):
        """Start again mid-run (after a fault or a long gap): the stationary prior, whatever
        ``initial`` was. The 'rest' prior holds the sea force at zero, which a sea already
        running contradicts: the smooth force model then takes seconds to catch up and the
        absolute heave errs by the difference meanwhile."""
        self.reset(initial='stationary')

    def reset(self, initial=None):
        """Start again at the mean state (at rest, equilibrium) with the prior covariance
        (``initial``: 'rest' or 'stationary', default the filter's own)."""
        if initial is not None and initial not in INITIAL_PRIORS:
            raise InputError(_SOURCE, 'initial', initial, f'must be one of {INITIAL_PRIORS}')
        chosen, self.initial = self.initial, initial or self.initial
        kf = ConsiderKalmanFilter(self.dim_x, self.dim_z, self.considered_states)
        F, Q, _ = self.transition(self.dt)
        kf.F, kf.Q = F.copy(), Q.copy()
        self._H, self._D = self._measurement()
        kf.H = self._H.copy()
        kf.R = self.R.copy()
        kf.x = np.zeros((self.dim_x, 1))
        kf.P = self.prior_covariance()
        self.initial = chosen
        self.kf = kf
        self.t = None
        self.steps = 0
        self._sample_damping = None
        self.last_nis = None
        self.last_used = np.zeros(self.dim_z, bool)
        self._clipped_until = np.full(len(self.full_scale), -math.inf)

    @property
    def considered_states(self):
        """Columns of the sensor-error terms the update never corrects (Schmidt consider
        states), by ``sensor_error_update``: the scale factors (``T[a, a]``) for
        'estimate_misalignment', every term for 'consider', none for 'estimate'."""
        if self.sensor_error_update == 'estimate':
            return np.zeros(0, int)
        if self.sensor_error_update == 'consider':
            return self._term_col.copy()
        diagonal = [a == j for _, a, j in self.accel_sensor_terms + self.gyro_sensor_terms]
        return self._term_col[np.asarray(diagonal, bool)]

    def set_damping(self, c):
        """Damper coefficients (N s/m, one per suspension) in force from now on (``damping``);
        the model takes them on the damping grid (``model_damping``, :meth:`on_damping_grid`)."""
        c = np.asarray(c, float).reshape(-1)
        if c.shape != (self.n_strokes,) or not np.all(np.isfinite(c)):
            raise InputError(_SOURCE, 'damping', c.tolist(),
                             f'must be {self.n_strokes} finite values (N s/m) for '
                             f'{self.model.suspension_names}')
        self.damping = np.clip(c, self.model.sus_c_min, self.model.sus_c_max)
        self.model_damping = self.on_damping_grid(self.damping)

    def _sampled(self):
        """Remember the damping the last step ran at: the IMUs took the sample at that step's
        stamp under it (the plant's reading at a stamp is the left limit, SensorEmulator and
        the vessel_plant node alike)."""
        self._sample_damping = (self.damping.copy(), self.model_damping.copy())

    @contextlib.contextmanager
    def at_sample_damping(self):
        """The damping under which the IMU sample at the step's start was taken, in force for
        the anti-alias states' advance by that sample. A semi-active damper switches at the
        stamp: read with the new coefficient, each switch of a skid's damper from 1 to 20 kN s/m
        put a false 20 m/s^2 step into the skid's accelerometer model, and the sealab UKF with
        the contact transform diverged in 7 s of skyhook on-off."""
        before = self._sample_damping
        if before is None:
            yield
            return
        now = (self.damping, self.model_damping)
        self.damping, self.model_damping = before
        try:
            yield
        finally:
            self.damping, self.model_damping = now

    def measurement_vector(self, imu=None, strokes=None, t=None):
        """(z, used) from IMU readings {mount: (f (3,), w (3,)) or None} and strokes (n_s,).

        An IMU reading beyond ``full_scale`` is not used. With ``rejects_saturation`` one at or
        beyond SATURATION_FRACTION of it is a clip: not in ``used`` but in ``censored`` (row,
        value, sign: the reading is at least / at most the value), and its channel's readings
        are not used until ``saturation_hold`` seconds after it (``t``, s: the step's time;
        without it only the clipped reading itself)."""
        z = np.zeros(self.dim_z)
        used = np.zeros(self.dim_z, bool)
        imu = imu or {}
        self.censored = []
        for row, (mount, axis, sensor) in enumerate(self._imu_channels):
            reading = imu.get(mount)
            part = None if reading is None else reading[sensor]      # 0 accel, 1 gyro
            if part is not None:
                raw = float(part[axis])
                gravity = self.gravity if axis == 2 and sensor == 0 else 0.0
                z[row], used[row] = raw - gravity, math.isfinite(raw)
                if used[row] and abs(raw) > self.full_scale[row] * FULL_SCALE_TOLERANCE:
                    used[row] = False
                    self.out_of_range_readings += 1
                elif used[row] and self.rejects_saturation:
                    if abs(raw) >= SATURATION_FRACTION * self.full_scale[row]:
                        self._clipped_until[row] = (-math.inf if t is None
                                                    else t + self.saturation_hold)
                        used[row] = False
                        self.censored.append((row, z[row], math.copysign(1.0, raw)))
                    elif t is not None and t <= self._clipped_until[row]:
                        used[row] = False
                    self.saturated_readings += int(not used[row])
        row = len(self._imu_channels)
        if strokes is not None:
            s = np.asarray(strokes, float).reshape(-1)
            if s.shape != (self.n_strokes,):
                raise InputError(_SOURCE, 'strokes', s.shape,
                                 f'must hold {self.n_strokes} values for '
                                 f'{self.model.suspension_names}')
            ok = np.isfinite(s) & (s > self.stroke_low) & (s < self.stroke_high)
            self.stroke_out_of_range_readings += int(np.count_nonzero(np.isfinite(s) & ~ok))
            z[row:] = np.where(ok, s, 0.0)
            used[row:] = ok
        z[~used] = 0.0
        # f_z rows read g + a: the filter's z is the reading less g (done above).
        return z, used

    def step(self, t, imu=None, strokes=None):
        """Advance to time t (s) and fuse the readings given; return the state (dim_x,).

        ``imu``: {mount: (specific force (3,), angular rate (3,))}, a mount absent or None is
        missing; ``strokes``: the potentiometer readings (n_s,), None or NaN entries missing,
        saturated ones (outside ``stroke_range``) not fused. The first call only fuses.
        """
        t = float(t)
        if self.t is not None:
            dt = t - self.t
            if not 0.0 < dt <= MAX_STEP:
                raise InputError(_SOURCE, 't', t, f'must be later than the previous step '
                                 f'{self.t!r} by at most {MAX_STEP:g} s (reset first)')
            # The damping in force is in F, Q and H (see the module docstring: not an input).
            F, Q, _ = self.transition(dt)
            if self.antialias_states:
                with self.at_sample_damping():
                    F, shift = self._antialias_transition(F, dt)
            self.kf.predict(F=F, Q=Q)
            if self.antialias_states:
                self.kf.x[self.slice_aa, 0] += shift
        elif self.antialias_states:
            self._start_antialias()
        z, used = self.measurement_vector(imu, strokes, t)
        self._H, self._D = self._measurement()
        H, offset = self.linearised_measurement(self.state_vector)
        extra = self.bilinear_variance(self.kf.P)
        if self.antialias_states:
            H, offset, extra = self._antialias_readings(H, offset, extra)
        z = np.where(used, z + offset, 0.0)
        R = self.R + np.diag(extra)
        self.kf.update(z[:, None], R=R, H=H * used[:, None] if not used.all() else H)
        y = self.kf.y[used, 0]
        S = self.kf.S[np.ix_(used, used)]
        for row, value, sign in self.censored:
            self._censored_update(row, value + offset[row], sign, H[row], R[row, row])
        with np.errstate(over='ignore', invalid='ignore'):   # a corrupted step: see fault()
            self.last_nis = float(y @ np.linalg.solve(S, y)) if used.any() else 0.0
        self.last_used = used
        self.t = t
        self.steps += 1
        self._sampled()
        return self.x

    def _censored_update(self, row, bound, sign, h, r):
        """Fuse a clipped reading as what it says: the reading of row ``h`` (noise variance
        ``r``) is at least ``bound`` (``sign`` +1; at most, -1). The state and the reading are
        jointly Gaussian before it, so conditioning on the truncation moves the mean by
        ``P h' (E - mu) / s^2`` and shrinks the covariance by ``P h' h P (1 - V / s^2) / s^2``,
        with ``E``, ``V`` the truncated normal's moments (the Tobit Kalman filter, Allik et
        al. 2016, IEEE TSP 64(2)). A pseudo-reading ``mu + (E - mu) / (1 - V / s^2)`` of
        variance ``s^2 / (1 - V / s^2) - h P h'`` gives the same through the filter's own
        (consider) update."""
        x, P = self.kf.x[:, 0], self.kf.P
        mu, spread = float(h @ x), float(h @ P @ h)
        s2 = spread + r
        s = math.sqrt(s2)
        alpha = sign * (bound - mu) / s
        lam = math.exp(-0.5 * alpha * alpha - 0.5 * math.log(2.0 * math.pi)
                       - scipy.special.log_ndtr(-alpha))     # inverse Mills ratio
        learnt = lam * (lam - alpha)                        # 1 - V / s^2, in (0, 1)
        if not learnt > CENSORED_MIN_INFORMATION:
            return                        # the prediction is past the clip already
        H = np.zeros((self.dim_z, self.dim_x))
        H[row] = h
        z = np.zeros((self.dim_z, 1))
        z[row] = mu + sign * s * lam / learnt
        R = np.eye(self.dim_z)
        R[row, row] = s2 / learnt - spread
        self.kf.update(z, R=R, H=H)

    # -- the anti-alias states (antialias_states) ---------------------------------------------

    def _element_rows(self):
        """(J (n_imu_rows, dim_x), offset) of the sensing elements' output linearised at the
        estimate: ``v = J x - offset`` (the undelayed IMU rows with their bias and sensor-error
        terms, as linearised_measurement gives them)."""
        J, offset = self.linearised_measurement(self.state_vector)
        k = self.n_imu_rows
        return J[:k], offset[:k]

    def _antialias_transition(self, F, dt):
        """F with the anti-alias states' input rows, and the states' affine shift: each
        channel's ``s`` takes ``sum_j A^j B v`` over the step's samples, v at its start."""
        J, offset = self._element_rows()
        gain = np.zeros(self.aa_order)
        power = np.eye(self.aa_order)
        for _ in range(self._imu_samples(dt)):
            gain += power @ self.aa_B
            power = self.aa_A @ power
        F = F.copy()
        F[self.slice_aa] += np.kron(J, gain[:, None])
        return F, -np.kron(offset, gain)

    def _antialias_readings(self, H, offset, extra):
        """The IMU rows through the filter: ``y = C s + D v``."""
        k, order, aa = self.n_imu_rows, self.aa_order, self.slice_aa.start
        H = H.copy()
        offset = offset.copy()
        extra = extra.copy()
        H[:k] *= self.aa_D
        offset[:k] *= self.aa_D
        extra[:k] *= self.aa_D ** 2
        for c in range(k):
            H[c, aa + c * order:aa + (c + 1) * order] = self.aa_C
            if self.antialias_noise == 'state':
                H[c, self.slice_aa_noise.start + c] = self.aa_D
        return H, offset, extra

    def _start_antialias(self):
        """The anti-alias states at the steady state of the elements' output at the first
        step (as the IMU model starts its filter), with the covariance that follows, plus the
        filtered sensor noise already in them."""
        J, offset = self._element_rows()
        L = np.kron(J, self.aa_steady[:, None])
        T = np.eye(self.dim_x)
        T[self.slice_aa] = L
        kf = self.kf
        kf.x = T @ kf.x
        kf.x[self.slice_aa, 0] -= np.kron(offset, self.aa_steady)
        P = T @ kf.P @ T.T
        P[self.slice_aa, self.slice_aa] += self._antialias_start_noise()
        noise = self.slice_aa_noise
        P[noise, :] = P[:, noise] = 0.0
        P[noise, noise] = np.diag(self._aa_noise_var[:noise.stop - noise.start])
        kf.P = 0.5 * (P + P.T)

    # -- sanity --------------------------------------------------------------------------------

    @property
    def absurd_displacement(self):
        """The bound (m) on a heave or stroke estimate and its std (see ABSURD_RANGE_FACTOR)."""
        span = self.model.sus_upper_limit - self.model.sus_lower_limit
        span = span[np.isfinite(span)]
        return ABSURD_RANGE_FACTOR * float(span.max()) if span.size else ABSURD_DISPLACEMENT

    @property
    def last_nis(self):
        """NIS of the last update (None before the first step, 0.0 with no reading used)."""
        return self._last_nis

    @last_nis.setter
    def last_nis(self, value):
        # Every step sets it (None at a reset): the window of the divergence check follows.
        self._last_nis = value
        if value is None:
            self._nis_window = collections.deque(
                maxlen=max(1, int(round(DIVERGENCE_WINDOW / self.dt))))
        elif math.isfinite(value):
            self._nis_window.append(value)

    def _divergence(self):
        """Why the innovations say the filter has diverged (DIVERGENCE_NIS_RATIO), or None."""
        window = self._nis_window
        if len(window) < window.maxlen:
            return None
        median = float(np.median(window))
        if median <= DIVERGENCE_NIS_RATIO * self.dim_z:
            return None
        return (f'diverged: median NIS {median:.3g} over the last {DIVERGENCE_WINDOW:g} s, '
                f'above {DIVERGENCE_NIS_RATIO:g} x its {self.dim_z} measurement rows')

    def fault(self):
        """None if the estimate is sane, else why not (the offending states, once each).

        Not sane: any state or covariance entry NaN or inf; a translation (heave) dof or a
        stroke, or its std, beyond :attr:`absurd_displacement`; a rotation dof or its std beyond
        ABSURD_ANGLE; innovations far beyond their covariance for DIVERGENCE_WINDOW (a
        diverged filter). A filter with a fault must be reset (its estimate is not to be used).
        """
        x, P = self.state_vector, self.kf.P
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
            bad = [name for name, ok in zip(self.state_names, np.isfinite(x)
                                            & np.all(np.isfinite(P), axis=1)) if not ok]
            return f'non-finite state or covariance: {", ".join(bad)}'
        limit = self.absurd_displacement
        q, var = x[self.slice_q], np.diag(P)[self.slice_q]
        strokes, stroke_var = self.strokes, self.stroke_variances
        checks = []
        for i, label in enumerate(self.model.dof_labels):
            bound = ABSURD_ANGLE if label.endswith(('.roll', '.pitch')) else limit
            checks.append((f'q:{label}', q[i], var[i], bound))
        for i, name in enumerate(self.model.suspension_names):
            checks.append((f'stroke:{name}', strokes[i], stroke_var[i], limit))
        bad = [f'{name} = {value:.3g} (std {math.sqrt(max(v, 0.0)):.3g}, bound {bound:g})'
               for name, value, v, bound in checks
               if abs(value) > bound or v > bound * bound or v < 0.0]
        return f'absurd estimate: {"; ".join(bad)}' if bad else self._divergence()

    # -- HeaveEstimator interface (stamp bookkeeping) -----------------------------------------

    @property
    def input_names(self):
        """Inputs per stamp: one per fused IMU mount ((f, w) each), then 'stroke' (n_s,)."""
        return tuple(self.mounts) + ('stroke',)

    def stamp_step(self, t, values):
        """One step from values in input_names order (None = missing)."""
        imu = {mount: value for mount, value in zip(self.mounts, values[:-1])
               if value is not None}
        return self.step(t, imu, values[-1])

    def estimate(self, stamp_ns, missing):
        return StateEstimate(stamp_ns, self, missing)

    # -- results -----------------------------------------------------------------------------

    @property
    def state_vector(self):
        """The estimate as a 1-D view (filterpy's KalmanFilter keeps a column)."""
        return self.kf.x[:, 0]

    @property
    def x(self):
        return self.state_vector.copy()

    @property
    def P(self):
        return self.kf.P.copy()

    @property
    def strokes(self):
        return self.model.sus_G @ self.state_vector[self.slice_q]

    @property
    def stroke_rates(self):
        return self.model.sus_G @ self.state_vector[self.slice_v]

    @property
    def stroke_variances(self):
        G = self.model.sus_G
        return np.einsum('ij,jk,ik->i', G, self.kf.P[self.slice_q, self.slice_q], G)

    @property
    def stroke_rate_variances(self):
        G = self.model.sus_G
        return np.einsum('ij,jk,ik->i', G, self.kf.P[self.slice_v, self.slice_v], G)


def sea_force(model, u, ud):
    """The generalised sea force ``E_u u + E_v u'`` (N, n) of a record of the inputs."""
    return np.asarray(u, float) @ model.E_u.T + np.asarray(ud, float) @ model.E_v.T


def disturbance_from_record(model, u, ud, dt):
    """(sigma_d (n,), w0) of the generalised sea force ``E_u u + E_v u'`` over a sea record.

    ``sigma_d`` per dof is its standard deviation; ``w0`` (rad/s) its mean frequency
    ``sqrt(var(d') / var(d))`` (Rice's zero-crossing frequency) over the dofs, weighted by their
    variance. This is the design sea state: the scenario's spectrum, not the plant's response.
    """
    return _force_statistics(sea_force(model, u, ud), dt)


def _force_statistics(force, dt):
    """:func:`disturbance_from_record` of a force record (N, n) sampled every dt."""
    sigma = force.std(axis=0)
    rate = np.diff(force, axis=0) / dt
    var, var_rate = force.var(axis=0), rate.var(axis=0)
    if not np.any(var > 0):
        raise InputError(_SOURCE, 'sea record', 'no sea force', 'the record must excite the '
                         'vessel (a calm sea has no wave frequency)')
    w0 = math.sqrt(var_rate.sum() / var.sum())
    return sigma, w0


class SeaModel(typing.NamedTuple):
    """The filter's sea-force model fitted to a sea record (:func:`sea_model_from_record`)."""

    force_std: np.ndarray      # (n,) stationary std of the generalised sea force per dof
    frequency: float           # w0 of the resonator (rad/s)
    damping_ratio: float       # its zeta
    bandwidth: float           # half-power bandwidth of the record's spectrum (rad/s)
    colour_ratio: float = DEFAULT_COLOUR_RATIO   # wc / w0 (fitted when a step is given)


def resonance_fit(record, dt, with_bandwidth=False):
    """(w0, zeta) of a resonator fitted to a record (N, k): the peak of its summed Welch
    spectrum and the half-power band ``zeta = (w_high - w_low) / (2 w0)`` around it (the
    half-power bandwidth of a resonance, e.g. Chopra, *Dynamics of Structures*, sec. 3.2.5),
    zeta kept in [ZETA_MIN, ZETA_MAX]."""
    from scipy import signal
    record = np.asarray(record, float).reshape(len(record), -1)
    fs = 1.0 / dt
    nperseg = min(len(record), int(2 ** round(math.log2(SPECTRUM_WINDOW * fs))))
    f, psd = signal.welch(record - record.mean(axis=0), fs=fs, nperseg=nperseg, axis=0)
    w, total = 2.0 * math.pi * f, psd.sum(axis=1)
    peak = int(np.argmax(total[1:])) + 1
    half = total >= 0.5 * total[peak]
    low = peak
    while low > 0 and half[low - 1]:
        low -= 1
    high = peak
    while high < len(w) - 1 and half[high + 1]:
        high += 1

    def crossing(i, j):   # the half-power level between bins i and j, linearly
        return w[i] + (0.5 * total[peak] - total[i]) * (w[j] - w[i]) / (total[j] - total[i])
    w_low = crossing(low - 1, low) if low > 0 else w[0]
    w_high = crossing(high, high + 1) if high < len(w) - 1 else w[-1]
    w0 = float(w[peak])
    zeta = float(np.clip((w_high - w_low) / (2.0 * w0), ZETA_MIN, ZETA_MAX))
    return (w0, zeta, float(w_high - w_low)) if with_bandwidth else (w0, zeta)


def linear_model_residual(model, u, ud, dt, window=RESIDUAL_WINDOW):
    """``M q'' + C q' + K q`` along the core's own (nonlinear) response to the first
    ``window`` seconds of a sea record: the generalised force the linear model needs to follow
    the plant. Where every contact stays wet and no end stop is met it is the sea force
    ``E_u u + E_v u'``; with contacts lifting off it adds what they rectify and slam.

    Returns None where that response does not stay finite (a model the core's stepping
    cannot hold: the plant will report it; the filter then fits the sea force alone).
    """
    return _residual_response(model, u, ud, dt, window)[0]


def _residual_response(model, u, ud, dt, window=RESIDUAL_WINDOW):
    """(:func:`linear_model_residual`, whether that response stayed linear: every contact
    wet and no end stop met, so that the residual is the sea force)."""
    from sealab_ros.core.simulate import simulate
    keep = min(len(u), max(2, int(round(window / dt)) + 1))
    t = np.arange(keep) * dt
    with np.errstate(over='ignore', invalid='ignore'):
        try:
            result = simulate(model, t, np.asarray(u, float)[:keep],
                              np.asarray(ud, float)[:keep], output_every=1)
        except (InputError, FloatingPointError, OverflowError, np.linalg.LinAlgError):
            return None, False
        residual = result.a @ model.M.T + result.v @ model.C.T + result.q @ model.K.T
    if not np.all(np.isfinite(residual)):
        return None, False
    return residual, bool(np.all(result.contact_wet) and not np.any(result.end_stop_active))


_BLOCKS = collections.OrderedDict()   # coupling pattern -> its blocks (a filter has few)


def _coupled_blocks(coupled):
    """Connected components of a symmetric boolean coupling matrix (scipy's csgraph), kept
    per pattern: the pattern is the same for every damping, and finding them costs more than
    the smaller blocks save."""
    key = (coupled.shape, np.packbits(coupled).tobytes())
    blocks = _BLOCKS.get(key)
    if blocks is None:
        from scipy.sparse import csgraph, csr_matrix
        _, blocks = csgraph.connected_components(csr_matrix(coupled), directed=False)
        _BLOCKS[key] = blocks
        if len(_BLOCKS) > MATRIX_CACHE_SIZE:
            _BLOCKS.popitem(last=False)
    return blocks


def block_van_loan(A, G, dt):
    """``(F, Q, blocks)`` of ``x' = A x + G w`` (unit white ``w``) over ``dt``: van Loan's
    method (``filterpy.common.van_loan_discretization``) on each block of states that ``A``
    or ``G G^T`` couple, ``blocks`` the block of each state. Exact like the whole, and far
    cheaper where most states are apart (the IMU biases, sensor terms and anti-alias states
    of the state filter: 69 states of which 32 coupled on the rescue catamaran), which
    matters because the filter builds F and Q for every new damping."""
    W = G @ G.T
    blocks = _coupled_blocks((A != 0.0) | (A.T != 0.0) | (W != 0.0))
    F = np.zeros_like(A, dtype=float)
    Q = np.zeros_like(A, dtype=float)
    sizes = np.bincount(blocks)
    alone = np.flatnonzero(sizes[blocks] == 1)   # x' = a x + w: closed form
    a, w = A[alone, alone], W[alone, alone]
    F[alone, alone] = np.exp(a * dt)
    with np.errstate(divide='ignore', invalid='ignore'):
        Q[alone, alone] = np.where(a == 0.0, w * dt, w * np.expm1(2.0 * a * dt) / (2.0 * a))
    for block in np.flatnonzero(sizes > 1):
        idx = np.flatnonzero(blocks == block)
        cross = np.ix_(idx, idx)
        F[cross], Q[cross] = van_loan_discretization(A[cross], G[idx], dt)
    return F, Q, blocks


def sea_model_from_record(model, u, ud, dt, step=None, accel_noise_std=None, nonlinear=False):
    """Fit the filter's sea-force model to the scenario's sea (a record of its inputs).

    The generalised sea force ``E_u u + E_v u'`` of the record gives per dof its std
    ``sigma_d`` and, summed over the dofs, a Welch spectrum. A resonator ``s / (s^2 + 2 zeta
    w0 s + w0^2)`` peaks at ``w0`` with half-power bandwidth ``2 zeta w0``; ``w0`` is the
    spectrum's peak and ``zeta = (w_high - w_low) / (2 w0)`` of its half-power band (the
    half-power bandwidth of a resonance, e.g. Chopra, *Dynamics of Structures*, sec. 3.2.5):
    a regular sea gets a narrow resonator, a wind sea a broader one. ``zeta`` is kept in
    [ZETA_MIN, ZETA_MAX]: the lower bound is what the Welch window resolves.

    With ``step`` (the filter step, s) the colour corner ``wc = colour_ratio w0`` is fitted
    too, and ``zeta`` refitted with it (:func:`sea_force_fit`): they set how much the force
    changes over one step, what the accelerometer innovations see. ``accel_noise_std``
    (m/s^2) is the accelerometer's.
    ``nonlinear``: fit to :func:`linear_model_residual` instead (for a sea in which contacts
    lift off: the linear filter's ``d`` must carry what the linear model leaves out). Where
    nothing lifts off within the residual's window it is the sea force there, and the whole
    record's sea force is fitted instead; elsewhere the shape is the window's, the std the
    whole record's sea force's scaled by what the residual adds over the window.
    """
    sea = sea_force(model, u, ud)
    residual, linear = _residual_response(model, u, ud, dt) if nonlinear else (None, True)
    if residual is None or linear:
        # Where nothing lifted off in the window the residual is the sea force there and
        # tells no more than the whole record does (rescue, Hs 0.15 m, seeds 1-8: heave error
        # 1.82 -> 1.67 mm with the shape fitted over 120 s instead of 20 s; docs/estimator.md
        # item 22); a residual the core cannot hold falls back to the sea force too.
        force = sea
        sigma, _ = _force_statistics(sea, dt)
    else:
        # The residual covers RESIDUAL_WINDOW of the record only: 20 s of a wind sea put the
        # rescue pontoons' force std anywhere in 178-296 N where the whole 120 s give
        # 267-271 N (Hs 0.15 m, eight seeds). So the std is the whole record's sea force's,
        # times what the residual adds to it over the window (lift-off, slams).
        force = residual
        window, lifted = sea[:len(residual)].std(axis=0), residual.std(axis=0)
        ratio = np.divide(lifted, window, out=np.ones_like(lifted), where=window > 0.0)
        sigma = np.where(window > 0.0, sea.std(axis=0) * ratio, lifted)
    w0, zeta, bandwidth = resonance_fit(force, dt, with_bandwidth=True)
    colour = DEFAULT_COLOUR_RATIO
    if step is not None:
        noise = DEFAULT_ACCEL_NOISE_STD if accel_noise_std is None else accel_noise_std
        zeta, colour = sea_force_fit(force, dt, step, w0, zeta, noise * np.diag(model.M))
    return SeaModel(sigma, w0, zeta, bandwidth, colour)


def accel_noise_std(imu, dt):
    """White-noise std (m/s^2, vertical axis) of an ImuModel or preset name (default
    mems_16g) read at 1 / dt: what :func:`sea_model_from_record` weighs the record with."""
    if imu is None:
        imu = 'mems_16g'
    if isinstance(imu, str):
        imu = ImuModel.preset(imu, input_rate_hz=1.0 / dt, output_rate_hz=1.0 / dt, seed=0)
    cov = np.asarray(imu_covariance(imu).linear_acceleration, float).reshape(3, 3)
    return float(math.sqrt(cov[2, 2]))


def sea_force_fit(force, dt, step, w0, zeta, force_noise_std, fit_damping=True,
                  concentrate=False, zeta_min=None, zeta_horizon=None):
    """``(zeta, wc / w0)`` of the wave-force model by maximum likelihood on the record (the
    prediction-error method; Ljung, *System Identification*, 1999, ch. 7).

    Each dof's force, sampled at the filter step and read with the noise ``force_noise_std``
    (an accelerometer's noise times the dof's inertia), is run through the steady-state
    Kalman predictor of the model ``[xi, d, eta, eta']`` (stationary std of that dof's
    force). The record is the noise-free force (the design sea's ``E_u u + E_v u'``), so the
    reading's noise is added in expectation: it reaches the innovations through the
    predictor's innovation filter ``h`` (``h_0 = 1``) as ``R sum h_k^2``, and the expected
    log-likelihood ``-1/2 sum (log S + (e_k^2 + R sum h^2) / S)`` is what is maximised
    (without it the innovations lacked the noise that S holds, read e^2/S ~0.5 at the
    optimum, and the fit chose a force smoother over a step than the sea: rescue corner 8.9
    against 10.8 w0, docs/estimator.md item 23). The summed log-likelihood is maximised over
    ``log(wc / w0)`` in [0, log COLOUR_RATIO_MAX], with ``wc`` at most ``1 / step``, and, with
    ``fit_damping``, jointly over ``log zeta`` in [ZETA_FIT_MIN, ZETA_MAX] from the spectral
    ``zeta``. The corner sets how rough the force is over a step (a regular sea gets a low
    one, a wind sea's tail seen through the contact damping a high one); ``zeta`` how much new
    force each step brings: the half-power band of a Welch spectrum resolves neither a regular
    sea's line (ZETA_MIN) nor a wind sea's predictability at the filter step (the rescue
    JONSWAP at Hs 0.15 m: spectral 0.17, fitted 0.04; the regular Fridsma sea: 0.03 and
    the floor), and the innovations are what the filter lives on.

    ``concentrate`` (not the estimator's default): the record's mean and the predictor's
    initial state are estimated inside each evaluation by least squares (concentrated out of
    the likelihood) instead of being the sample mean and zero. On a line (a regular sea)
    both matter: the sample mean over a part period leaves a constant the resonator cannot
    hold (-0.52 N of a 290 N hull-heave force on the Fridsma sea), and a narrow resonator's
    steady-state predictor started at zero locks on only over the whole record, so the
    default criterion keeps zeta up (docs/estimator.md item 24). ``zeta_min``: the lower
    bound of zeta (default ZETA_FIT_MIN).

    ``zeta_horizon`` (s, an option; with ``fit_damping``): ``zeta`` by the prediction error
    that far ahead instead (the k-step-ahead predictor of the same steady-state filter,
    ``k = zeta_horizon / step``; Ljung 1999, sec. 7.2; its mean and initial state
    concentrated out), the corner by the one-step criterion at each ``zeta``. One step ahead,
    the likelihood lives on the force's roughness and leaves the peak's width loose (a
    rescue JONSWAP: 0.011 with corner 15 w0, the sea's half-power zeta 0.17); the heave
    integrates the force over a good part of a period, so a quarter period ahead weighs the
    width (0.035-0.037 there; item 24).
    """
    from scipy import optimize, signal
    k = max(1, int(round(step / dt)))
    record = np.asarray(force, float)[::k]
    sigma = record.std(axis=0)
    use = sigma > 0
    record, sigma = record[:, use] - record[:, use].mean(axis=0), sigma[use]
    noise = np.maximum(np.asarray(force_noise_std, float)[use], 1e-9)
    T = k * dt
    H = np.array([[0.0, 1.0, 0.0, 0.0]])
    n = len(record)
    # The innovation filter's impulse response over the record's length, as its innovations
    # (its discrete Lyapunov sum is ill-conditioned here: the resonator's xi leaves a
    # closed-loop pole near 1 that the reading barely sees).
    impulse = np.zeros(n)
    impulse[0] = 1.0
    ones = np.ones(n)

    def cost(log_ratio, z):
        F, Q_unit, unit = _discrete_wave_force_chain(w0, z, math.exp(log_ratio) * w0, T)
        total = 0.0
        for j in range(record.shape[1]):
            Q = Q_unit * (sigma[j] / unit) ** 2
            R = np.array([[noise[j] ** 2]])
            try:
                P = scipy.linalg.solve_discrete_are(F.T, H.T, Q, R)
            except (ValueError, np.linalg.LinAlgError):
                return math.inf
            S = float((H @ P @ H.T)[0, 0]) + R[0, 0]
            if not S > 0.0:             # a Riccati solution lost to round-off
                return math.inf
            K = F @ P @ H.T / S                    # predictor gain
            # Innovations e = y - H x, x+ = (F - K H) x + K y: a 4th-order linear filter.
            b, a = signal.ss2tf(F - K @ H, K, -H, np.eye(1))
            e = signal.lfilter(b[0], a, record[:, j])
            if concentrate:
                e = _less_mean_and_start(e, signal.lfilter(b[0], a, ones), F - K @ H, H)
            h = signal.lfilter(b[0], a, impulse)
            total += n * math.log(S) + (float(e @ e) + n * R[0, 0] * float(h @ h)) / S
        return total
    # The corner must be resolved by the step (wc T <= 1), or the colouring is white noise.
    high = math.log(max(1.0, min(COLOUR_RATIO_MAX, 1.0 / (w0 * T))))
    if high <= 0.0:
        return zeta, 1.0

    def corner_at(z):
        return optimize.minimize_scalar(lambda r: cost(r, z), bounds=(0.0, high),
                                        method='bounded', options={'xatol': 0.02})
    corner = corner_at(zeta)
    if not fit_damping:
        return zeta, float(math.exp(corner.x))
    log_zeta_bounds = (math.log(ZETA_FIT_MIN if zeta_min is None else zeta_min),
                       math.log(ZETA_MAX))
    if zeta_horizon is not None:
        steps_ahead = max(2, int(round(zeta_horizon / T)))
        corners = {}

        def horizon_cost(log_zeta):
            z = math.exp(log_zeta)
            corners[z] = math.exp(corner_at(z).x)
            F, Q_unit, unit = _discrete_wave_force_chain(w0, z, corners[z] * w0, T)
            return sum(_k_step_cost(record[:, j], F, Q_unit * (sigma[j] / unit) ** 2,
                                    noise[j] ** 2, steps_ahead)
                       for j in range(record.shape[1]))
        best = optimize.minimize_scalar(horizon_cost, bounds=log_zeta_bounds,
                                        method='bounded', options={'xatol': 0.05})
        z = math.exp(best.x)
        return float(z), float(corners.get(z, math.exp(corner_at(z).x)))
    # Both at once from there (the two trade: a broader resonator with a smoother drive).
    bounds = [(0.0, high), log_zeta_bounds]
    start = [corner.x, float(np.clip(math.log(zeta), *bounds[1]))]
    joint = optimize.minimize(lambda p: cost(p[0], math.exp(p[1])), start,
                              method='Nelder-Mead', bounds=bounds,
                              options={'xatol': 0.01, 'fatol': 1e-3 * abs(corner.fun) + 1e-9,
                                       'initial_simplex': [start, [start[0] + 0.3, start[1]],
                                                           [start[0], start[1] - 0.3]]})
    best = joint.x if joint.fun < corner.fun else start
    return float(math.exp(best[1])), float(math.exp(best[0]))


def _k_step_cost(y, F, Q, R, k):
    """Gaussian cost ``m log S_k + (e.e + m R (1 + g.g)) / S_k`` of the k-step-ahead
    prediction errors ``e`` of the force chain's steady-state predictor (F, Q, reading noise
    variance R) on the noise-free record ``y`` (its mean and initial state concentrated out;
    the reading's noise added in expectation through the predictor's impulse response g, as
    in sea_force_fit)."""
    from scipy import signal
    H = np.array([[0.0, 1.0, 0.0, 0.0]])
    try:
        P = scipy.linalg.solve_discrete_are(F.T, H.T, Q, np.array([[R]]))
    except (ValueError, np.linalg.LinAlgError):
        return math.inf
    K = F @ P @ H.T / (P[1, 1] + R)
    closed = F - K @ H
    Hk = H @ np.linalg.matrix_power(F, k - 1)     # y[t + k - 1] from the state at t
    S = (Hk @ P @ Hk.T)[0, 0] + R
    power = np.eye(4)
    for _ in range(k - 1):
        S += (H @ power @ Q @ power.T @ H.T)[0, 0]
        power = F @ power
    if not S > 0.0:
        return math.inf
    n = len(y)
    m = n - k + 1
    b, a = signal.ss2tf(closed, K, Hk, np.zeros((1, 1)))
    error = y[k - 1:] - signal.lfilter(b[0], a, y)[:m]
    constant = 1.0 - signal.lfilter(b[0], a, np.ones(n))[:m]
    error = _less_mean_and_start(error, constant, closed, Hk)
    impulse = np.zeros(n)
    impulse[0] = 1.0
    g = signal.lfilter(b[0], a, impulse)
    return float(m * math.log(S) + (error @ error + m * R * (1.0 + g @ g)) / S)


def potentiometer(stroke, noise_std, stroke_range, rng):
    """Linear potentiometer: stroke + white noise of ``noise_std``, clipped to its range."""
    s = np.asarray(stroke, float)
    reading = s + (rng.normal(0.0, noise_std, s.shape) if noise_std > 0 else 0.0)
    return np.clip(reading, stroke_range[0], stroke_range[1])


def imu_bias_history(imu, gravity, n):
    """(accel (n, 3), gyro (n, 3)) effective bias of an ImuModel at rest, level, over n samples.

    A twin of ``imu`` (same seed, same constants and in-run bias streams) without white noise
    and quantisation reads a level IMU at rest; its reading less gravity is the bias truth:
    turn-on and fixed bias, misalignment and scale factor acting on g, and the in-run drift.
    """
    twin = ImuModel(imu.input_rate_hz, imu.output_rate_hz,
                    accel=dataclasses.replace(imu.accel_spec, noise_density=0.0,
                                              resolution_bits=None),
                    gyro=dataclasses.replace(imu.gyro_spec, noise_density=0.0,
                                             resolution_bits=None),
                    antialias_hz=imu.antialias_hz, antialias_order=imu.antialias_order,
                    seed=imu._seed_seq)
    level = np.zeros((n * imu.decimation, 3))
    level[:, 2] = gravity
    block = twin.simulate(level, np.zeros_like(level))
    return block.accel - level[::imu.decimation], block.gyro


# --------------------------------------------------------------------------------------------
# Stamp bookkeeping adapter (HeaveEstimator feeds either filter) and its estimate record
# --------------------------------------------------------------------------------------------

class StateEstimate:
    """The state filter's answer for one stamp (copies): what the node publishes."""

    __slots__ = ('stamp_ns', 'x', 'P', 'strokes', 'stroke_rates', 'stroke_variances',
                 'stroke_rate_variances', 'missing')

    def __init__(self, stamp_ns, sf, missing):
        self.stamp_ns = stamp_ns
        self.x = sf.x
        self.P = sf.P
        self.strokes = sf.strokes
        self.stroke_rates = sf.stroke_rates
        self.stroke_variances = sf.stroke_variances
        self.stroke_rate_variances = sf.stroke_rate_variances
        self.missing = missing


# --------------------------------------------------------------------------------------------
# Offline runs: sensors emulated on a core simulation, the filter run over them
# --------------------------------------------------------------------------------------------


class SensorEmulator:
    """The graph's sensors on core states: one seeded ImuModel per mount and the potentiometers.

    As in the node graph, each IMU samples the truth at the control rate (input = output rate,
    the preset's anti-alias filter) and the potentiometers read the stroke with white noise of
    ``stroke_noise_std``, clipped to ``stroke_range``. Seeds: ``seed * 1000 + mount index``
    for the IMUs (as imu_sensor's default), ``seed + 7_000_003`` for the strokes.
    """

    def __init__(self, model, rate_hz, mounts=None, preset='mems_16g', seed=0,
                 stroke_noise_std=0.001, stroke_range=None):
        self.model = model
        self.mounts = list(model.mount_names if mounts is None else mounts)
        self.imus = {m: ImuModel.preset(preset, input_rate_hz=rate_hz, output_rate_hz=rate_hz,
                                        seed=seed * 1000 + i)
                     for i, m in enumerate(self.mounts)}
        self.stroke_noise_std = float(stroke_noise_std)
        if stroke_range is None:
            stroke_range = (np.full(model.n_suspensions, -np.inf),
                            np.full(model.n_suspensions, np.inf))
        self.stroke_range = stroke_range
        self.rng = np.random.default_rng(seed + 7_000_003)

    def read(self, snap):
        """({mount: (f, w)}, strokes) for one Snapshot of the plant."""
        from sealab_ros.core.simulate import mount_reading
        imu = {}
        for mount in self.mounts:
            f, w = mount_reading(self.model, mount, snap)
            block = self.imus[mount].process_block(f[None, :], w[None, :])
            imu[mount] = (block.accel[0], block.gyro[0])
        strokes = potentiometer(snap.stroke, self.stroke_noise_std, self.stroke_range, self.rng)
        return imu, strokes

    def read_record(self, result):
        """(readings {mount: (accel (N, 3), gyro (N, 3))}, strokes (N, n_s)) for a whole run."""
        readings = {}
        for mount in self.mounts:
            f, w = result.mount_specific_force(mount)
            block = self.imus[mount].simulate(f, w)
            readings[mount] = (block.accel, block.gyro)
        strokes = potentiometer(result.stroke, self.stroke_noise_std, self.stroke_range,
                                self.rng)
        return readings, strokes

    def sensor_error_truth(self, sf):
        """The true scale-factor and misalignment terms T[a, j] in StateFilter sf's order."""
        accel = [self.imus[m]._accel.transform[a, j] - float(a == j)
                 for m, a, j in sf.accel_sensor_terms]
        gyro = [self.imus[m]._gyro.transform[a, j] - float(a == j)
                for m, a, j in sf.gyro_sensor_terms]
        return np.array(accel + gyro)

    def bias_truth(self, n):
        """(n, n_accel_bias + n_gyro_bias) bias truth in a StateFilter's channel order."""
        return {m: imu_bias_history(imu, self.model.gravity, n) for m, imu in self.imus.items()}


def chi2_bounds(dim, n_samples, level=0.95):
    """Two-sided bounds of a time-averaged NEES/NIS of ``dim`` dof over ``n_samples`` samples.

    ``n_samples * mean`` is chi-square with ``n_samples * dim`` dof for a consistent filter
    whose samples are independent (Bar-Shalom, Li, Kirubarajan, *Estimation with Applications
    to Tracking and Navigation*, 2001, sec. 5.4.2).
    """
    from scipy import stats
    alpha = 1.0 - level
    dof = n_samples * dim
    return (stats.chi2.ppf(alpha / 2, dof) / n_samples,
            stats.chi2.ppf(1 - alpha / 2, dof) / n_samples)


def independent_samples(series):
    """Effective number of independent samples of a stationary series, ``N / tau``.

    ``tau = -1 + 2 sum_m G_m`` is the integrated autocorrelation time by Geyer's initial
    positive sequence: the pair sums ``G_m = rho_2m + rho_2m+1`` (``rho_0 = 1``) are summed
    while positive (Geyer 1992, Statist. Sci. 7(4), sec. 3.3). A constant series is one
    sample: whatever it holds, it drew it once.
    """
    x = np.asarray(series, float)
    if x.ndim != 1 or len(x) < 2 or not np.all(np.isfinite(x)):
        raise InputError('independent_samples', 'series', f'{x.shape} values',
                         'a finite 1-D series of at least 2 samples')
    x = x - x.mean()
    if not np.any(x):
        return 1
    n = len(x)
    spectrum = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(spectrum * np.conj(spectrum), 2 * n)[:n]
    rho = acf / acf[0]
    pairs = rho[:n - n % 2].reshape(-1, 2).sum(axis=1)
    negative = np.flatnonzero(pairs <= 0.0)
    stop = negative[0] if negative.size else len(pairs)
    tau = -1.0 + 2.0 * float(np.sum(pairs[:stop]))
    return max(1, min(n, int(n / max(tau, 1.0))))


@dataclasses.dataclass
class OfflineRun:
    """Filter estimates against the truth of one core run (arrays over the filter steps)."""

    t: np.ndarray
    x: np.ndarray                 # (N, dim_x) estimates
    truth: np.ndarray             # (N, dim_checked) true q, q', biases
    checked: np.ndarray           # indices of x with a truth
    nees: np.ndarray              # (N,) e' P^-1 e over the checked states
    nees_motion: np.ndarray       # (N,) the same over q, q' alone (their marginal P)
    nees_sensor: np.ndarray       # (N,) over the biases and sensor-error terms alone
    nis: np.ndarray               # (N,) innovations' NIS over the rows used
    nis_dim: np.ndarray           # (N,) rows used
    variances: np.ndarray         # (N, dim_checked) the filter's variances of them
    filter: object

    def rms_error(self, index, since=0.0):
        """RMS error of checked state ``index`` (an index into x) after ``since`` seconds."""
        column = list(self.checked).index(index)
        sel = self.t >= since
        return float(np.sqrt(np.mean((self.x[sel, index] - self.truth[sel, column]) ** 2)))

    @property
    def motion_dim(self):
        """Dimension of nees_motion: q and q'."""
        return 2 * self.filter.n

    @property
    def sensor_dim(self):
        """Dimension of nees_sensor: the biases and the sensor-error terms."""
        return len(self.checked) - self.motion_dim

    def averages(self, since, stride):
        """(mean NEES, NEES dim, mean NIS, mean NIS dim, samples) over every stride-th step."""
        sel = np.flatnonzero(self.t >= since)[::stride]
        return (float(self.nees[sel].mean()), len(self.checked), float(self.nis[sel].mean()),
                float(self.nis_dim[sel].mean()), len(sel))


def run_filter_offline(sf, result, sensors, drop=None):
    """Run StateFilter ``sf`` over a core SimulationResult sampled at the filter step.

    ``result``: output of :func:`~sealab_ros.core.simulate.simulate` kept at the control
    period (``output_every = control_every``); ``sensors``: a SensorEmulator. ``drop``: None or
    a bool array (N,) of steps whose readings are all missing (predict only).
    """
    n = sf.n
    readings, strokes = sensors.read_record(result)
    bias = sensors.bias_truth(len(result.t))
    bias_truth = np.column_stack(
        [bias[m][0][:, a] for m, a in sf.accel_channels]
        + [bias[m][1][:, a] for m, a in sf.gyro_channels]).reshape(len(result.t), -1)
    checked = np.r_[0:2 * n, sf.slice_accel_bias.start:sf.dim_x]
    terms = np.broadcast_to(sensors.sensor_error_truth(sf), (len(result.t), len(sf._term_col)))
    truth = np.column_stack([result.q, result.v, bias_truth, terms])
    N = len(result.t)
    x = np.empty((N, sf.dim_x))
    nees = np.empty(N)
    nees_motion = np.empty(N)
    nees_sensor = np.empty(N)
    motion = slice(0, 2 * n)
    sensor = slice(2 * n, len(checked))
    nis = np.empty(N)
    nis_dim = np.empty(N)
    variances = np.empty((N, len(checked)))
    damping = result.damping
    for k in range(N):
        sf.set_damping(damping[k - 1] if k else damping[0])
        if drop is not None and drop[k]:
            xk = sf.step(result.t[k], {}, None)
        else:
            xk = sf.step(result.t[k], {m: (readings[m][0][k], readings[m][1][k])
                                       for m in sf.mounts}, strokes[k])
        x[k] = xk
        P = sf.kf.P[np.ix_(checked, checked)]
        e = truth[k] - xk[checked]
        nees[k] = e @ np.linalg.solve(P, e)
        nees_motion[k] = e[motion] @ np.linalg.solve(P[motion, motion], e[motion])
        nees_sensor[k] = e[sensor] @ np.linalg.solve(P[sensor, sensor], e[sensor])
        nis[k] = sf.last_nis
        nis_dim[k] = np.count_nonzero(sf.last_used)
        variances[k] = np.diag(P)
    return OfflineRun(t=result.t, x=x, truth=truth, checked=checked, nees=nees,
                      nees_motion=nees_motion, nees_sensor=nees_sensor, nis=nis,
                      nis_dim=nis_dim, variances=variances, filter=sf)
