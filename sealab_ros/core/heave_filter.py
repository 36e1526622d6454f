"""Heave Kalman filter of the state_estimator: cabin and unsprung heave from two IMUs and a stroke.

State, control input and measurement (SI units, z up, about static equilibrium)::

    x = [z_c, v_c, z_u, v_u]       cabin and unsprung vertical displacement and velocity
    u = [a_c, a_u],  a = f_z - g   vertical acceleration from the IMUs' vertical specific force
    z = [s, 0, 0]                  measured stroke, and two anchor pseudo-measurements

    x_k = F x_{k-1} + B u_k + w,   F = blkdiag([[1, T], [0, 1]]) x 2,
                                   B = blkdiag([[T^2 / 2], [T]]) x 2   (exact for constant a)
    z_k = H x_k + v,               H = [[1, 0, -1, 0],    s   ~ z_c - z_u
                                        [1, 0,  0, 0],    0   ~ z_c  (anchor)
                                        [0, 0,  1, 0]]    0   ~ z_u  (anchor)
    Q = q blkdiag([[T^3/3, T^2/2], [T^2/2, T]]) x 2,   q = accel_noise^2
    R = diag(stroke_noise_std^2, anchor_std^2, anchor_std^2)

Approximations (small angles, one point per body):

* ``a = f_z - g``: the IMU's z axis is taken as vertical; a body roll or pitch ``theta`` makes
  the error ``g (1 - cos theta)``, second order in theta;
* the stroke is taken as ``z_c - z_u``, the heave difference of the two bodies' IMU points (the
  cg of the cabin for a cg-mounted IMU). The real stroke is measured between the suspension's
  attachment points, ``z_c + y roll - x pitch - z_u(point)``; the roll or pitch lever arm is
  not in the model, so with a rolling cabin the filter puts that part of the stroke into the
  heave difference (the stroke estimate still follows the measured stroke, the velocities do
  not see the lever-arm rate);
* the anchor rows say that both bodies stay near mean sea level (their equilibrium) within
  ``anchor_std``. Without them the double integration of the accelerations drifts without
  bound (a constant accelerometer bias b gives b t^2 / 2); with them the filter is a high-pass
  double integrator whose corner frequency rises with ``accel_noise / anchor_std`` and whose
  heave offset for a bias b is about ``b / corner^2``. The stroke row ties the difference
  ``z_c - z_u`` to the potentiometer, so the stroke and stroke rate are far better known than
  the absolute heaves.

The control input of the step from ``t_{k-1}`` to ``t_k`` is the mean of the accelerations
read at both ends (trapezoid: the stamps are instants, and the mean is exact for an
acceleration linear over the step), or the one at ``t_k`` when the earlier one is missing.
A missing IMU makes that body's input zero for the step and adds ``MISSING_ACCEL_STD`` of
unknown constant acceleration to its process noise; a missing stroke skips the stroke row
(its row of H is zeroed, which gives it a zero gain: exactly a two-row update).

The filter itself is ``filterpy.kalman.KalmanFilter`` (Joseph-form update); this class builds
its matrices and keeps the bookkeeping of steps with missing inputs. No rclpy here.
"""

import numpy as np
from filterpy.common import Q_continuous_white_noise
from filterpy.kalman import KalmanFilter

from sealab_ros.core.errors import InputError, require_range

STANDARD_GRAVITY = 9.80665  # m/s^2
#: Std (m/s^2) of the unknown acceleration over a step whose IMU reading is missing: of the
#: order of the wave-induced vertical accelerations of a small craft (0.1 g).
MISSING_ACCEL_STD = 1.0
#: Initial std of the velocities (m/s); the displacements start with ``anchor_std``.
INITIAL_VELOCITY_STD = 0.5
#: Longest step (s) the filter predicts over; longer gaps are a restart's business.
MAX_STEP = 10.0

DIM_X = 4
DIM_Z = 3
DIM_U = 2
STATE_NAMES = ('z_c', 'v_c', 'z_u', 'v_u')
H_MATRIX = np.array([[1.0, 0.0, -1.0, 0.0],
                     [1.0, 0.0, 0.0, 0.0],
                     [0.0, 0.0, 1.0, 0.0]])
_SOURCE = 'HeaveFilter'


def transition_matrices(dt):
    """Return (F, B) of the two double integrators for a step ``dt`` (s), exact for constant a."""
    dt = require_range(_SOURCE, 'dt', dt, low=0.0, low_inclusive=False, high=MAX_STEP, unit='s')
    block_f = np.array([[1.0, dt], [0.0, 1.0]])
    block_b = np.array([[0.5 * dt * dt], [dt]])
    zero_f = np.zeros((2, 2))
    zero_b = np.zeros((2, 1))
    F = np.block([[block_f, zero_f], [zero_f, block_f]])
    B = np.block([[block_b, zero_b], [zero_b, block_b]])
    return F, B


def process_noise(dt, accel_noise):
    """Return Q (4 x 4): white acceleration noise of density ``accel_noise`` on each body.

    ``accel_noise`` (m/s^2/sqrt(Hz)) is taken as the spectral density ``q = accel_noise^2``
    of continuous white noise on the acceleration of each double integrator (filterpy's
    ``Q_continuous_white_noise``, ordered by body: [z_c, v_c, z_u, v_u]).
    """
    dt = require_range(_SOURCE, 'dt', dt, low=0.0, low_inclusive=False, high=MAX_STEP, unit='s')
    return Q_continuous_white_noise(dim=2, dt=dt, spectral_density=float(accel_noise) ** 2,
                                    block_size=2, order_by_dim=True)


def missing_input_noise(dt, std=MISSING_ACCEL_STD):
    """Return the 2 x 2 covariance of an unknown constant acceleration of ``std`` over ``dt``."""
    g = np.array([[0.5 * dt * dt], [dt]])
    return (std * std) * (g @ g.T)


class HeaveFilter:
    """Cabin and unsprung heave (and their rates) from two IMUs and one stroke sensor.

    ``dt`` is the nominal step (s, the control period); ``step`` may be given another one (a
    gap in the stamps), the matrices for it are built and cached. ``accel_noise``
    (m/s^2/sqrt(Hz)) sets Q, ``stroke_noise_std`` (m) and ``anchor_std`` (m) set R (see the
    module docstring). ``gravity`` (m/s^2) is subtracted from the vertical specific force.

    Use::

        hf = HeaveFilter(0.005, accel_noise=0.1, stroke_noise_std=0.001, anchor_std=0.5)
        hf.step(t, f_cabin, f_unsprung, stroke)   # any of the three may be None (missing)
        hf.x, hf.P, hf.stroke, hf.stroke_rate
    """

    def __init__(self, dt, accel_noise, stroke_noise_std, anchor_std, gravity=STANDARD_GRAVITY,
                 missing_accel_std=MISSING_ACCEL_STD):
        self.dt = require_range(_SOURCE, 'dt', dt, low=0.0, low_inclusive=False, high=MAX_STEP,
                                unit='s')
        self.accel_noise = require_range(_SOURCE, 'accel_noise', accel_noise, low=0.0,
                                         low_inclusive=False, unit='m/s^2/sqrt(Hz)')
        # A zero stroke noise would make S singular for a perfect sensor: floor it at 1 um.
        self.stroke_noise_std = max(require_range(_SOURCE, 'stroke_noise_std',
                                                  stroke_noise_std, low=0.0, unit='m'), 1e-6)
        self.anchor_std = require_range(_SOURCE, 'anchor_std', anchor_std, low=0.0,
                                        low_inclusive=False, unit='m')
        self.gravity = require_range(_SOURCE, 'gravity', gravity, low=0.0, unit='m/s^2')
        self.missing_accel_std = require_range(_SOURCE, 'missing_accel_std', missing_accel_std,
                                               low=0.0, unit='m/s^2')
        self.R = np.diag([self.stroke_noise_std ** 2, self.anchor_std ** 2,
                          self.anchor_std ** 2])
        self._matrices = {}
        self.kf = None
        self.t = None
        self.steps = 0
        self.reset()

    # -- matrices ----------------------------------------------------------------------------

    def matrices(self, dt):
        """Return (F, B, Q) for a step of ``dt`` seconds (cached per dt)."""
        key = round(float(dt), 12)
        cached = self._matrices.get(key)
        if cached is None:
            F, B = transition_matrices(dt)
            cached = (F, B, process_noise(dt, self.accel_noise))
            if len(self._matrices) > 64:
                self._matrices.clear()
            self._matrices[key] = cached
        return cached

    def reset(self):
        """Start again from rest at equilibrium: x = 0, P = diag(anchor^2, v0^2, ...)."""
        kf = KalmanFilter(dim_x=DIM_X, dim_z=DIM_Z, dim_u=DIM_U)
        F, B, Q = self.matrices(self.dt)
        kf.F, kf.B, kf.Q = F.copy(), B.copy(), Q.copy()
        kf.H = H_MATRIX.copy()
        kf.R = self.R.copy()
        kf.x = np.zeros((DIM_X, 1))
        kf.P = np.diag([self.anchor_std ** 2, INITIAL_VELOCITY_STD ** 2,
                        self.anchor_std ** 2, INITIAL_VELOCITY_STD ** 2])
        self.kf = kf
        self.t = None
        self.steps = 0
        self._last_accel = [None, None]

    # -- one step ----------------------------------------------------------------------------

    def step(self, t, f_cabin=None, f_unsprung=None, stroke=None):
        """Advance to time ``t`` (s) and fuse what is given; return the state x (4,).

        ``f_cabin``, ``f_unsprung``: vertical specific force (m/s^2) read at ``t`` by the cabin
        and the unsprung IMU; ``stroke`` (m): the measured stroke at ``t``. None means missing
        (see the module docstring). The first call only fuses the measurements (there is
        nothing to predict from); later calls predict from the previous ``t`` first, which
        must be earlier by at most MAX_STEP seconds.
        """
        t = require_range(_SOURCE, 't', t, unit='s')
        accel = []
        for name, value in (('f_cabin', f_cabin), ('f_unsprung', f_unsprung)):
            if value is None:
                accel.append(None)
                continue
            accel.append(require_range(_SOURCE, name, value, unit='m/s^2') - self.gravity)
        if stroke is not None:
            stroke = require_range(_SOURCE, 'stroke', stroke, unit='m')
        if self.t is not None:
            dt = t - self.t
            if not 0.0 < dt <= MAX_STEP:
                raise InputError(_SOURCE, 't', t, f'must be later than the previous step '
                                 f'{self.t!r} by at most {MAX_STEP:g} s (reset first)')
            self._predict(dt, accel)
        self._update(stroke)
        self._last_accel = accel
        self.t = t
        self.steps += 1
        return self.x

    def _predict(self, dt, accel):
        F, B, Q = self.matrices(dt)
        u = np.zeros((DIM_U, 1))
        Q = Q.copy()
        for i, (now, before) in enumerate(zip(accel, self._last_accel)):
            if now is None:
                block = slice(2 * i, 2 * i + 2)
                Q[block, block] += missing_input_noise(dt, self.missing_accel_std)
            else:
                u[i, 0] = now if before is None else 0.5 * (now + before)
        self.kf.predict(u=u, B=B, F=F, Q=Q)

    def _update(self, stroke):
        z = np.array([[0.0 if stroke is None else stroke], [0.0], [0.0]])
        H = self.kf.H
        if stroke is None:
            H = H_MATRIX.copy()
            H[0, :] = 0.0  # zero row: zero gain for it, the update uses the anchors only
        self.kf.update(z, R=self.R, H=H)

    # -- HeaveEstimator interface ------------------------------------------------------------

    input_names = property(lambda self: INPUTS)

    def stamp_step(self, t, values):
        """One step from values in INPUTS order (None = missing)."""
        return self.step(t, *values)

    def estimate(self, stamp_ns, missing):
        return Estimate(stamp_ns, self, missing)

    def fault(self):
        """None if state and covariance are finite, else why not (see HeaveEstimator)."""
        if np.all(np.isfinite(self.kf.x)) and np.all(np.isfinite(self.kf.P)):
            return None
        return f'non-finite state or covariance: x = {self.x.tolist()}'

    # -- results -----------------------------------------------------------------------------

    @property
    def x(self):
        """State [z_c, v_c, z_u, v_u] as a (4,) array (a copy)."""
        return self.kf.x[:, 0].copy()

    @property
    def P(self):
        """State covariance (4 x 4, a copy)."""
        return self.kf.P.copy()

    @property
    def stroke(self):
        """Estimated stroke z_c - z_u (m)."""
        return float(self.kf.x[0, 0] - self.kf.x[2, 0])

    @property
    def stroke_rate(self):
        """Estimated stroke rate v_c - v_u (m/s)."""
        return float(self.kf.x[1, 0] - self.kf.x[3, 0])

    @property
    def stroke_variance(self):
        """Variance of z_c - z_u (m^2)."""
        P = self.kf.P
        return float(P[0, 0] + P[2, 2] - 2.0 * P[0, 2])

    @property
    def stroke_rate_variance(self):
        """Variance of v_c - v_u ((m/s)^2)."""
        P = self.kf.P
        return float(P[1, 1] + P[3, 3] - 2.0 * P[1, 3])


# --------------------------------------------------------------------------------------------
# Stamp bookkeeping: one filter step per control-period stamp, in order
# --------------------------------------------------------------------------------------------

#: The three inputs of a step, in the order of HeaveFilter.step's arguments.
INPUTS = ('cabin', 'unsprung', 'stroke')


class _Invalid:
    __slots__ = ()

    def __repr__(self):
        return 'INVALID'


#: A value for an input that arrived for its stamp but cannot be used (NaN, malformed).
INVALID = _Invalid()
#: A backward jump of the stamps longer than this (ns) is a restart, whatever else holds.
RESTART_JUMP_NS = 1_000_000_000
#: How many processed stamps' missing inputs are remembered to recognise late stragglers.
MISSING_HISTORY = 1000
#: Counters HeaveEstimator keeps (all start at 0).
COUNTERS = ('predict_only', 'dropped', 'out_of_order', 'duplicates', 'restarts', 'gaps',
            'filter_resets')


class Estimate:
    """The filter's answer for one stamp: state, covariance and which inputs it lacked."""

    __slots__ = ('stamp_ns', 'x', 'P', 'stroke', 'stroke_rate', 'stroke_variance',
                 'stroke_rate_variance', 'missing')

    def __init__(self, stamp_ns, hf, missing):
        self.stamp_ns = stamp_ns
        self.x = hf.x
        self.P = hf.P
        self.stroke = hf.stroke
        self.stroke_rate = hf.stroke_rate
        self.stroke_variance = hf.stroke_variance
        self.stroke_rate_variance = hf.stroke_rate_variance
        self.missing = missing

    def __repr__(self):
        return (f'Estimate(stamp_ns={self.stamp_ns}, x={self.x.round(6).tolist()}, '
                f'missing={self.missing})')


class HeaveEstimator:
    """Feed a filter from inputs that arrive one by one, each tagged with its stamp.

    The filter is a HeaveFilter or a :class:`sealab_ros.core.state_filter.StateFilter`: any
    object with ``input_names``, ``stamp_step(t, values)``, ``estimate(stamp_ns, missing)``
    and ``reset()``. ``add(stamp_ns, name, value)`` takes one input (``name`` in the filter's
    ``input_names``: for a HeaveFilter INPUTS, the cabin or unsprung vertical specific force
    or the stroke; ``value`` the reading or INVALID) and returns the
    estimates it completes, oldest first. Rules, all on stamps (never on arrival times, so a
    run gives the same answers however its messages are scheduled):

    * a stamp is processed once all three inputs have arrived for it (an INVALID one counts as
      arrived: the step goes on without it, at once), always in stamp order;
    * the oldest waiting stamp is processed with what it has once a stamp more than
      ``max_wait_periods`` periods newer has an input (missing IMU: zero-input prediction with
      more process noise; missing stroke: no stroke row). Each stamp so processed counts
      'predict_only', each input that never came 'dropped'; later newer stamps wait behind an
      incomplete older one, so the order of the steps never changes;
    * an input for a stamp already processed is refused ('out_of_order'), or, if it is for
      stamp 0 again (an input already used at stamp 0) or from more than RESTART_JUMP_NS
      before the newest stamp, starts the filter again ('restarts'): a new run or a
      bag replayed from its start. A late straggler for stamp 0 (an input that stamp 0 was
      processed without) is refused like any other. After a restart, inputs of the earlier
      run still on their way (for a stamp it was waiting on, or a straggler for a stamp it
      went on without) are refused as well when they are far ahead of the new run's stamps,
      so the order in which the topics deliver around a restart does not matter;
    * a second input of the same name for a waiting stamp is refused ('duplicates');
    * a step longer than 1.5 periods (stamps without any input in between) counts 'gaps'; a
      step longer than MAX_STEP restarts the filter;
    * safety net: a step that raises ``LinAlgError`` or ``FloatingPointError`` (a singular
      innovation covariance) is a fault; after every step the filter's ``fault()`` (if it
      has one) is asked whether
      its state is sane (finite; for a StateFilter also not absurd, ABSURD_RANGE_FACTOR). If
      not, the filter is reset ('filter_resets'; ``on_fault(stamp_ns, reason)``, if given, is
      told why) and the fresh filter takes that stamp's readings again (a first step only
      fuses); if even that is not sane the filter is reset once more and the stamp gets no
      estimate. An estimate returned is always a sane one.

    Refusals are the caller's to count as 'rejected' too: ``add`` returns None for a refused
    input (and [] for an accepted one that completes nothing). ``counts`` holds the counters
    of COUNTERS; ``on_count(name, n)``, if given, is called on every change.
    ``before_step(stamp_ns)``, if given, is called just before each step of the filter to
    that stamp: what the step's model needs of that stamp besides its inputs (the state
    filter's damping in force) is set there, by stamp, not when a message happens to arrive.
    """

    def __init__(self, heave_filter, period_ns, max_wait_periods=2, on_count=None,
                 on_fault=None, before_step=None):
        if not all(hasattr(heave_filter, a) for a in ('input_names', 'stamp_step', 'estimate',
                                                      'reset')):
            raise InputError('HeaveEstimator', 'heave_filter', type(heave_filter).__name__,
                             'must be a HeaveFilter or a StateFilter')
        self.inputs = tuple(heave_filter.input_names)
        if isinstance(period_ns, bool) or not isinstance(period_ns, (int, np.integer)) \
                or period_ns <= 0:
            raise InputError('HeaveEstimator', 'period_ns', period_ns, 'must be an integer > 0')
        if isinstance(max_wait_periods, bool) or \
                not isinstance(max_wait_periods, (int, np.integer)) or max_wait_periods < 0:
            raise InputError('HeaveEstimator', 'max_wait_periods', max_wait_periods,
                             'must be an integer >= 0')
        self.filter = heave_filter
        self._step_failure = None
        self.period_ns = int(period_ns)
        self.max_wait_periods = int(max_wait_periods)
        self._wait_ns = self.max_wait_periods * self.period_ns + self.period_ns // 2
        self.counts = dict.fromkeys(COUNTERS, 0)
        self._on_count = on_count
        self._on_fault = on_fault
        self._before_step = before_step
        self.pending = {}
        self._missing = {}  # processed stamp -> inputs it lacked (recent ones, over restarts)
        self.reset(count=False)

    def reset(self, count=True):
        """Forget every waiting input and restart the filter (counted as a restart)."""
        self.filter.reset()
        # Stamps the run before a restart was waiting on: inputs for them still on their way
        # (topics are not ordered with each other) must not enter the new run.
        self._abandoned = set(self.pending)
        self.pending = {}
        self.last_ns = None       # last processed stamp
        self.newest_ns = None     # newest stamp seen (processed or waiting)
        if count:
            self._count('restarts')

    def _count(self, name, n=1):
        self.counts[name] = self.counts.get(name, 0) + n
        if self._on_count is not None:
            self._on_count(name, n)

    def add(self, stamp_ns, name, value):
        """Take one input; return the estimates it completes, or None if it is refused."""
        if name not in self.inputs:
            raise InputError('HeaveEstimator', 'name', name, f'must be one of {self.inputs}')
        stamp_ns = int(stamp_ns)
        if self.last_ns is not None and stamp_ns <= self.last_ns:
            if self._is_restart(stamp_ns, name):
                self.reset()
            else:
                self._count('out_of_order')
                return None
        elif self._from_earlier_run(stamp_ns, name):
            self._count('out_of_order')
            return None
        slot = self.pending.setdefault(stamp_ns, {})
        if name in slot:
            self._count('duplicates')
            return None
        slot[name] = value
        if self.newest_ns is None or stamp_ns > self.newest_ns:
            self.newest_ns = stamp_ns
        return self._flush()

    def flush_all(self):
        """Process every waiting stamp now, with what it has (end of a run)."""
        out = []
        while self.pending:
            estimate = self._process(min(self.pending))
            if estimate is not None:
                out.append(estimate)
        return out

    def _is_restart(self, stamp_ns, name):
        missing = self._missing.get(stamp_ns)
        if missing is not None and name in missing:
            return False  # a straggler: its stamp went on without it
        if stamp_ns == 0:
            return True
        return self.newest_ns - stamp_ns > RESTART_JUMP_NS

    def _from_earlier_run(self, stamp_ns, name):
        """Tell a late input of the run before a restart, far ahead of the new run's stamps."""
        if self.newest_ns is None or stamp_ns - self.newest_ns <= self._wait_ns + self.period_ns:
            return False
        return stamp_ns in self._abandoned or name in self._missing.get(stamp_ns, ())

    def _flush(self):
        out = []
        while self.pending:
            oldest = min(self.pending)
            if len(self.pending[oldest]) < len(self.inputs) and \
                    self.newest_ns - oldest <= self._wait_ns:
                break
            estimate = self._process(oldest)
            if estimate is not None:
                out.append(estimate)
        return out

    def _process(self, stamp_ns):
        slot = self.pending.pop(stamp_ns)
        values = []
        for name in self.inputs:
            value = slot.get(name)
            values.append(None if value is None or value is INVALID else value)
        missing = tuple(n for n, v in zip(self.inputs, values) if v is None)
        absent = sum(1 for n in self.inputs if n not in slot)
        if missing:
            self._count('predict_only')
        if absent:
            self._count('dropped', absent)
        if self.last_ns is not None:
            step = stamp_ns - self.last_ns
            if step * 1e-9 > MAX_STEP:
                self._restart_filter()
                self._count('restarts')
            elif 2 * step > 3 * self.period_ns:
                self._count('gaps')
        self._step(stamp_ns, values)
        self.last_ns = stamp_ns
        self._missing[stamp_ns] = missing
        if len(self._missing) > MISSING_HISTORY:
            del self._missing[next(iter(self._missing))]
        if self._sane(stamp_ns):
            return self.filter.estimate(stamp_ns, missing)
        self._step(stamp_ns, values)   # the fresh filter: fuse only
        if self._sane(stamp_ns):
            return self.filter.estimate(stamp_ns, missing)
        return None   # this stamp's own readings corrupt a fresh filter: no estimate

    def _step(self, stamp_ns, values):
        if self._before_step is not None:
            self._before_step(stamp_ns)
        self._step_failure = None
        try:
            self.filter.stamp_step(stamp_ns * 1e-9, values)
        except (np.linalg.LinAlgError, FloatingPointError) as error:
            # A singular innovation covariance or a covariance that lost definiteness: the
            # filter's state is half-updated, so it is a fault like a non-finite one.
            self._step_failure = f'step failed: {type(error).__name__}: {error}'

    def _restart_filter(self):
        """Mid-run restart: the filter's own restart() where it has one (the state filter's
        stationary prior), else reset()."""
        getattr(self.filter, 'restart', self.filter.reset)()

    def _sane(self, stamp_ns):
        """True if the filter's state is sane; else reset it, count and report why."""
        check = getattr(self.filter, 'fault', None)
        reason = self._step_failure or (check() if check is not None else None)
        if reason is None:
            return True
        self._restart_filter()
        self._count('filter_resets')
        if self._on_fault is not None:
            self._on_fault(stamp_ns, reason)
        return False
