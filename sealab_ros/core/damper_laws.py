"""Semi-active damper control laws: the damping coefficient to command, one per suspension.

Conventions (SI units, vertical, upward positive):

* a suspension joins a sprung body (cabin, platform, hull) to an unsprung one (hull, pontoon,
  skid); its stroke is ``s = z_sprung - z_unsprung`` and its stroke rate ``s_dot``;
* the damper force on the sprung body is ``F = -c * s_dot`` (the unsprung body gets ``-F``),
  with ``c`` the damping coefficient (N s/m) the law commands, ``c_min <= c <= c_max``;
* 'absolute' velocities and accelerations are measured in an inertial frame; for a vessel that
  frame is mean sea level (MSL), whose vertical velocity is zero.

Because every law returns ``c >= c_min >= 0`` the damper can only dissipate,
``F * s_dot = -c * s_dot**2 <= 0``, whatever the inputs: the laws differ only in *when* and *how
much* they damp. Each law is a short class with ``command(state) -> c`` (an array of length n,
one entry per suspension); :class:`DamperActuator` adds the first-order bandwidth of a real
damper and :func:`make_law` builds a law from a plain dict (a YAML block).

Laws: :class:`Passive`, :class:`SkyhookOnOff`, :class:`SkyhookContinuous`,
:class:`GroundhookOnOff`, :class:`GroundhookContinuous`, :class:`HybridSkyGround`,
:class:`ADD`, :class:`MixedSkyhookADD`, :class:`ClippedOptimal`, :class:`SeaHook`. Any of them
can be wrapped in :class:`EndStopGuard` (spec key ``end_stop_guard``), which makes the damper
hard as a stroke runs into its end stop (or, with ``arrest_mass``, just hard enough to stop it
there).

Numerics: every sign test is made on signs, never on products (no underflow to 0, no overflow
to inf), ratios divide by ``max(|s_dot|, eps)`` and are >= 0 (at worst +inf) before the final
clip, so a command is always finite and never NaN, even for ``s_dot = 0`` or values near 1e308.
"""
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np
import scipy.linalg

from sealab_ros.core.errors import InputError, require_range

#: Default stroke-rate guard (m/s) of the continuous laws, see :func:`_hook`.
S_DOT_EPS = 1e-6
#: EndStopGuard defaults: the guard starts to act at ENGAGE of the distance from equilibrium
#: to a stop, on the stroke predicted LOOKAHEAD ahead; 0.02 s is two time constants of the
#: default 15 Hz damper (tau = 1 / (2 pi 15) = 10.6 ms), the time it needs to go hard.
END_STOP_ENGAGE = 0.7
END_STOP_LOOKAHEAD = 0.02

_MODES = ('continuous', 'on_off')


# --------------------------------------------------------------------------------------------
# Input state
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class DamperState:
    """What a damper law may read, one entry per suspension (arrays of length n).

    Attributes
    ----------
    stroke : s = z_sprung_point - z_unsprung_point (m).
    stroke_rate : s_dot (m/s); it need not equal ``sprung_velocity - unsprung_velocity``
        exactly (separate sensors), each law uses the signals its formula names.
    sprung_velocity : v_s, absolute vertical velocity of the sprung attachment point (m/s).
    unsprung_velocity : v_u, absolute vertical velocity of the unsprung attachment point (m/s).
    sprung_acceleration : a_s, absolute vertical acceleration of the sprung point (m/s2).
    sea_velocity : w_dot, rate of the sea-surface elevation under the skid as the moving skid
        sees it, d(eta)/dt + U d(eta)/dx along its path at forward speed U (m/s); for
        :class:`SeaHook`.
    sea_elevation : eta, sea-surface elevation above MSL under the skid (m).
    unsprung_elevation : elevation above MSL of the unsprung contact point (skid keel) (m);
        with ``sea_elevation`` it tells a wet skid (``<= eta``) from a dry one.
    plant_state : the state vector x of the linear model of :class:`ClippedOptimal` (length
        n_x, not per suspension).

    Only ``stroke`` and ``stroke_rate`` are compulsory; a law that needs a missing signal
    refuses the state with :class:`InputError`. Non-finite entries are refused here.
    """

    stroke: np.ndarray
    stroke_rate: np.ndarray
    sprung_velocity: np.ndarray = None
    unsprung_velocity: np.ndarray = None
    sprung_acceleration: np.ndarray = None
    sea_velocity: np.ndarray = None
    sea_elevation: np.ndarray = None
    unsprung_elevation: np.ndarray = None
    plant_state: np.ndarray = None

    def __post_init__(self):
        n = None
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            array = _finite_vector('DamperState', f.name, value)
            if f.name != 'plant_state':
                if n is None:
                    n = array.size
                elif array.size != n:
                    raise InputError('DamperState', f.name, array.shape,
                                     f'must have the length of stroke ({n})')
            object.__setattr__(self, f.name, array)

    @property
    def n(self):
        """Number of suspensions."""
        return self.stroke.size

    @classmethod
    def zeros(cls, n, signals=(), plant_states=0):
        """Zeros in stroke, stroke_rate and the named ``signals`` of ``n`` suspensions (the
        rest None), and ``plant_states`` zeros of plant_state if any: what a start-up check
        feeds a law to learn whether it needs a signal a source lacks (its InputError names
        the field)."""
        zeros = np.zeros(n)
        others = dict.fromkeys(signals, zeros)
        if plant_states:
            others['plant_state'] = np.zeros(plant_states)
        return cls(stroke=zeros, stroke_rate=zeros, **others)

    @classmethod
    def from_velocities(cls, stroke, sprung_velocity, unsprung_velocity, **others):
        """Build a state whose stroke rate is ``sprung_velocity - unsprung_velocity``."""
        v_s = _finite_vector('DamperState', 'sprung_velocity', sprung_velocity)
        v_u = _finite_vector('DamperState', 'unsprung_velocity', unsprung_velocity)
        return cls(stroke=stroke, stroke_rate=v_s - v_u, sprung_velocity=v_s,
                   unsprung_velocity=v_u, **others)


def damper_force(c, stroke_rate):
    """Return the damper force on the sprung body, ``F = -c * s_dot`` (N)."""
    with np.errstate(over='ignore'):
        return -np.asarray(c, dtype=float) * np.asarray(stroke_rate, dtype=float)


def dissipated_power(c, stroke_rate):
    """Return ``F * s_dot = -c * s_dot**2`` (W), the power the damper puts into the stroke.

    It is <= 0 for a dissipative (semi-active) damper; the power it dissipates is its negative.
    """
    c = np.asarray(c, dtype=float)
    s_dot = np.asarray(stroke_rate, dtype=float)
    with np.errstate(over='ignore'):
        return -c * s_dot * s_dot


# --------------------------------------------------------------------------------------------
# Base class
# --------------------------------------------------------------------------------------------

class DamperLaw:
    """Common interface: ``command(state)`` returns c (N s/m), ``c_min <= c <= c_max``.

    ``c_min``/``c_max`` (and gains) are scalars or arrays of length n (one per suspension).
    Subclasses implement ``_command(state)``, which may return any finite or +inf value;
    the base class broadcasts and clips it into the bounds.
    """

    name = ''
    #: Constructor parameters :func:`make_law` may take from a spec (besides c_min, c_max).
    required = ()
    optional = ()
    #: Values :func:`make_law` passes for constructor arguments a spec may leave out.
    spec_defaults = {}

    def __init__(self, c_min, c_max):
        self.c_min, self.c_max = _bounds(type(self).__name__, c_min, c_max)

    def command(self, state):
        """Return the commanded damping coefficient c (N s/m), one per suspension."""
        for field, value in vars(self).items():
            if isinstance(value, np.ndarray) and value.ndim == 1:
                self._per(state, field, value)
        c = np.broadcast_to(np.asarray(self._command(state), dtype=float), (state.n,))
        return np.clip(c, self.c_min, self.c_max)

    __call__ = command

    def force(self, state):
        """Return the damper force on the sprung bodies, ``-command(state) * s_dot`` (N)."""
        return damper_force(self.command(state), state.stroke_rate)

    def _command(self, state):
        raise NotImplementedError

    def _per(self, state, field, value):
        """Broadcast a scalar or per-suspension parameter to the n of the state."""
        try:
            return np.broadcast_to(value, (state.n,))
        except ValueError:
            raise InputError(type(self).__name__, field, np.shape(value),
                             f'must be a scalar or have one entry per suspension '
                             f'({state.n})') from None

    def _need(self, state, *names):
        """Return the named signals of the state, refusing it if one is missing."""
        values = []
        for name in names:
            value = getattr(state, name)
            if value is None:
                raise InputError(type(self).__name__, name, None,
                                 f'required by the {self.name} law')
            values.append(value)
        return values

    def __repr__(self):
        params = ', '.join(f'{p}={getattr(self, p)!r}' for p in self.required + self.optional
                           if hasattr(self, p) and p not in ('A', 'B', 'Q', 'R', 'N'))
        params = params + ', ' if params else ''
        return f'{type(self).__name__}({params}c_min={self.c_min!r}, c_max={self.c_max!r})'


# --------------------------------------------------------------------------------------------
# Laws
# --------------------------------------------------------------------------------------------

class Passive(DamperLaw):
    """Constant damping, the passive baseline: ``c = c``.

    Without bounds the law is its own range (``c_min = c_max = c``); with bounds ``c`` must lie
    in them (a fixed setting of the same semi-active damper).
    """

    name = 'passive'
    required = ('c',)

    def __init__(self, c, c_min=None, c_max=None):
        self.c = _param('Passive', 'c', c, low=0.0, unit='N s/m')
        if c_min is None and c_max is None:
            super().__init__(self.c, self.c)
            return
        super().__init__(c_min, c_max)
        if np.any(self.c < self.c_min) or np.any(self.c > self.c_max):
            raise InputError('Passive', 'c', c,
                             f'must lie in [c_min, c_max] = [{c_min!r}, {c_max!r}] (N s/m)')

    def _command(self, state):
        return self.c


class SkyhookOnOff(DamperLaw):
    """On-off skyhook (Karnopp, Crosby & Harwood 1974).

    ``c = c_max if v_s * s_dot > 0 else c_min``. The ideal skyhook force ``-c_sky * v_s`` (a
    damper to an inertial 'sky') has the sign of the damper force ``-c * s_dot`` exactly when
    ``v_s * s_dot > 0``; then the damper is made hard, otherwise as soft as it goes. The
    boundary ``v_s * s_dot = 0`` gives c_min.

    Karnopp, Crosby, Harwood, Vibration control using semi-active force generators, ASME J.
    Eng. Industry 96 (1974) 619-626.
    """

    name = 'skyhook_on_off'

    def _command(self, state):
        v_s, s_dot = self._need(state, 'sprung_velocity', 'stroke_rate')
        return np.where(_same_sign(v_s, s_dot), self.c_max, self.c_min)


class SkyhookContinuous(DamperLaw):
    """Continuous (clipped) skyhook (Karnopp et al. 1974).

    ``c = clip(c_sky * v_s / s_dot, c_min, c_max) if v_s * s_dot > 0 else c_min``: the damper
    reproduces the skyhook force ``-c_sky * v_s`` whenever it can. Guard: the ratio is taken as
    ``c_sky * |v_s| / max(|s_dot|, eps)`` (``eps`` = 1e-6 m/s by default, far below any stroke-
    rate sensor resolution), so for ``|s_dot| < eps`` the force ``|c * s_dot| <= c_sky * |v_s|``
    never exceeds the ideal one and c stays finite; the force is continuous in s_dot.
    """

    name = 'skyhook_continuous'
    required = ('c_sky',)
    optional = ('eps',)

    def __init__(self, c_sky, c_min, c_max, eps=S_DOT_EPS):
        super().__init__(c_min, c_max)
        self.c_sky = _param('SkyhookContinuous', 'c_sky', c_sky, low=0.0, unit='N s/m')
        self.eps = _eps('SkyhookContinuous', eps)

    def _command(self, state):
        v_s, s_dot = self._need(state, 'sprung_velocity', 'stroke_rate')
        return _hook(self.c_sky, v_s, s_dot, self.eps)


class GroundhookOnOff(DamperLaw):
    """On-off groundhook (Valasek et al. 1997).

    ``c = c_max if -v_u * s_dot > 0 else c_min``. The ideal groundhook force on the unsprung
    body is ``-c_gnd * v_u`` (a damper to the ground); the damper puts ``+c * s_dot`` on it, so
    it can when ``-v_u * s_dot > 0``. Favours contact (road holding / skid on the water).

    Valasek, Novak, Sika, Vaculin, Extended ground-hook - new concept of semi-active control of
    truck's suspension, Vehicle System Dynamics 27 (1997) 289-303.
    """

    name = 'groundhook_on_off'

    def _command(self, state):
        v_u, s_dot = self._need(state, 'unsprung_velocity', 'stroke_rate')
        return np.where(_same_sign(-v_u, s_dot), self.c_max, self.c_min)


class GroundhookContinuous(DamperLaw):
    """Continuous groundhook (Valasek et al. 1997).

    ``c = clip(-c_ground * v_u / s_dot, c_min, c_max) if -v_u * s_dot > 0 else c_min``, with the
    same ``max(|s_dot|, eps)`` guard as :class:`SkyhookContinuous`.
    """

    name = 'groundhook_continuous'
    required = ('c_ground',)
    optional = ('eps',)

    def __init__(self, c_ground, c_min, c_max, eps=S_DOT_EPS):
        super().__init__(c_min, c_max)
        self.c_ground = _param('GroundhookContinuous', 'c_ground', c_ground, low=0.0,
                               unit='N s/m')
        self.eps = _eps('GroundhookContinuous', eps)

    def _command(self, state):
        v_u, s_dot = self._need(state, 'unsprung_velocity', 'stroke_rate')
        return _hook(self.c_ground, -v_u, s_dot, self.eps)


class HybridSkyGround(DamperLaw):
    """Hybrid skyhook-groundhook (Goncalves & Ahmadian 2003).

    ``c = clip(alpha * c_SH + (1 - alpha) * c_GH, c_min, c_max)`` with
    ``c_SH = gain * v_s / s_dot if v_s * s_dot > 0 else 0`` and
    ``c_GH = -gain * v_u / s_dot if -v_u * s_dot > 0 else 0`` (each term gated on its own, the
    ``sigma_sky``/``sigma_gnd`` of the paper); ``alpha = 1`` is skyhook, ``0`` groundhook.
    Same ``max(|s_dot|, eps)`` guard as :class:`SkyhookContinuous`.

    Goncalves, Ahmadian, A hybrid control policy for semi-active vehicle suspensions, Shock and
    Vibration 10 (2003) 59-69.
    """

    name = 'hybrid'
    required = ('alpha', 'gain')
    optional = ('eps',)

    def __init__(self, alpha, gain, c_min, c_max, eps=S_DOT_EPS):
        super().__init__(c_min, c_max)
        self.alpha = _param('HybridSkyGround', 'alpha', alpha, low=0.0, high=1.0)
        self.gain = _param('HybridSkyGround', 'gain', gain, low=0.0, unit='N s/m')
        self.eps = _eps('HybridSkyGround', eps)

    def _command(self, state):
        v_s, v_u, s_dot = self._need(state, 'sprung_velocity', 'unsprung_velocity',
                                     'stroke_rate')
        sky = _hook(self.alpha * self.gain, v_s, s_dot, self.eps)
        ground = _hook((1.0 - self.alpha) * self.gain, -v_u, s_dot, self.eps)
        return sky + ground


class ADD(DamperLaw):
    """Acceleration-driven damper (Savaresi, Silani & Bittanti 2005).

    ``c = c_max if a_s * s_dot > 0 else c_min``: the comfort-optimal on-off law for the sprung
    acceleration (the damper force then opposes the acceleration). Boundary gives c_min.

    Savaresi, Silani, Bittanti, Acceleration-Driven-Damper (ADD): an optimal control algorithm
    for comfort-oriented semiactive suspensions, ASME J. Dyn. Syst. Meas. Control 127 (2005)
    218-229.
    """

    name = 'add'

    def _command(self, state):
        a_s, s_dot = self._need(state, 'sprung_acceleration', 'stroke_rate')
        return np.where(_same_sign(a_s, s_dot), self.c_max, self.c_min)


class MixedSkyhookADD(DamperLaw):
    """Mixed skyhook-ADD, 1-sensor switching (Savaresi & Spelta 2007).

    ``c = c_max if (a_s**2 - alpha**2 v_s**2 <= 0 and v_s s_dot > 0)
    or (a_s**2 - alpha**2 v_s**2 > 0 and a_s s_dot > 0), else c_min``: skyhook where the motion
    is slower than the crossover ``alpha`` (rad/s), ADD where it is faster. The test is made as
    ``|a_s| > alpha |v_s|`` (equivalent, no overflow); for a harmonic motion at w it is
    ``w > alpha``. ``alpha = 0`` is ADD except where ``a_s = 0``: the paper's ``<= 0`` gives
    that boundary to skyhook (c_max if ``v_s s_dot > 0``, where ADD gives c_min).

    Savaresi, Spelta, Mixed sky-hook and ADD: approaching the filtering limits of a semi-active
    suspension, ASME J. Dyn. Syst. Meas. Control 129 (2007) 382-392.
    """

    name = 'mixed_sh_add'
    required = ('alpha',)

    def __init__(self, alpha, c_min, c_max):
        super().__init__(c_min, c_max)
        self.alpha = _param('MixedSkyhookADD', 'alpha', alpha, low=0.0, unit='rad/s')

    def _command(self, state):
        v_s, a_s, s_dot = self._need(state, 'sprung_velocity', 'sprung_acceleration',
                                     'stroke_rate')
        with np.errstate(over='ignore'):
            use_add = np.abs(a_s) > self.alpha * np.abs(v_s)
        hard = np.where(use_add, _same_sign(a_s, s_dot), _same_sign(v_s, s_dot))
        return np.where(hard, self.c_max, self.c_min)


class ClippedOptimal(DamperLaw):
    """Clipped-optimal LQR (Dyke, Spencer, Sain & Carlson 1996; Tseng & Hedrick 1994).

    Model ``x' = A x + B u (+ disturbance)``, u (length m = n suspensions) the damper forces on
    the sprung attachments (e.g. the B column of suspension i has +1/m_s on the sprung-velocity
    row and -1/m_u on the unsprung one), cost ``J = int(x'Qx + u'Ru + 2x'Nu) dt``. ``P``
    solves the continuous algebraic Riccati equation (``scipy.linalg.solve_continuous_are``),
    ``K = R^-1 (B'P + N')``, the desired force ``f_d = -K x`` is realised only where the damper
    can, ``f_d * s_dot < 0``: ``c = clip(-f_d / s_dot, c_min, c_max)``, else ``c_min``
    (same ``max(|s_dot|, eps)`` guard as :class:`SkyhookContinuous`). Reads
    ``state.plant_state``. Dyke et al. switch an MR-damper voltage on-off from the measured
    force; this is the continuous clipping of the same desired force.

    Dyke, Spencer, Sain, Carlson, Modeling and control of magnetorheological dampers for seismic
    response reduction, Smart Mater. Struct. 5 (1996) 565-575. Tseng, Hedrick, Semi-active
    control laws - optimal and sub-optimal, Vehicle System Dynamics 23 (1994) 545-569.
    """

    name = 'clipped_optimal'
    required = ('A', 'B', 'Q', 'R')
    optional = ('N', 'eps')

    def __init__(self, A, B, Q, R, c_min, c_max, N=None, eps=S_DOT_EPS):
        super().__init__(c_min, c_max)
        src = 'ClippedOptimal'
        self.A = _matrix(src, 'A', A)
        n_x = self.A.shape[0]
        if self.A.shape != (n_x, n_x):
            raise InputError(src, 'A', self.A.shape, 'must be a square matrix')
        self.B = _matrix(src, 'B', B)
        if self.B.shape[0] != n_x:
            raise InputError(src, 'B', self.B.shape, f'must have {n_x} rows (the size of A)')
        m = self.B.shape[1]
        self.Q = _matrix(src, 'Q', Q)
        if self.Q.shape != (n_x, n_x) or not np.allclose(self.Q, self.Q.T):
            raise InputError(src, 'Q', self.Q.tolist(), f'must be symmetric {n_x} x {n_x}')
        self.R = _matrix(src, 'R', R)
        if self.R.shape != (m, m) or not np.allclose(self.R, self.R.T) \
                or np.linalg.eigvalsh(self.R).min() <= 0.0:
            raise InputError(src, 'R', self.R.tolist(),
                             f'must be symmetric positive definite {m} x {m}')
        self.N = np.zeros((n_x, m)) if N is None else _matrix(src, 'N', N)
        if self.N.shape != (n_x, m):
            raise InputError(src, 'N', self.N.shape, f'must be {n_x} x {m}')
        self.eps = _eps(src, eps)
        try:
            self.P = scipy.linalg.solve_continuous_are(self.A, self.B, self.Q, self.R,
                                                       s=self.N)
        except (np.linalg.LinAlgError, ValueError) as error:
            raise InputError(src, 'A', self.A.tolist(),
                             f'(A, B) must be stabilisable and the cost detectable ({error})'
                             ) from None
        self.K = np.linalg.solve(self.R, self.B.T @ self.P + self.N.T)
        if not np.all(np.isfinite(self.K)) or \
                np.linalg.eigvals(self.A - self.B @ self.K).real.max() >= 0.0:
            raise InputError(src, 'Q', self.Q.tolist(),
                             'the LQR closed loop A - B K is not stable: check Q, R, N')

    def desired_force(self, x):
        """Return the LQR force ``f_d = -K x`` (N), one per suspension."""
        return -self.K @ _finite_vector('ClippedOptimal', 'plant_state', x)

    def _command(self, state):
        x, s_dot = self._need(state, 'plant_state', 'stroke_rate')
        if x.size != self.K.shape[1]:
            raise InputError('ClippedOptimal', 'plant_state', x.shape,
                             f'must have the {self.K.shape[1]} states of A')
        if self.K.shape[0] != state.n:
            raise InputError('ClippedOptimal', 'B', self.B.shape,
                             f'must have one input column per suspension ({state.n})')
        # f_d = -K x computed on x / max|x| (no inf - inf), the scale put back in the ratio.
        scale = float(np.max(np.abs(x)))
        unit = x / scale if scale > 0.0 else x
        minus_fd = self.K @ unit
        return _hook(scale, minus_fd, s_dot, self.eps)


class SeaHook(DamperLaw):
    """SEALAB sea-hook: skyhook hooked to mean sea level, optionally sea-following.

    Carcaterra, Scorrano, Pepe (SEALAB, three-wings jumping vehicle) name 'sea-hook dampers'
    the sky-hook re-adapted to a sea vessel without giving a formula; this is the design used
    here. The desired force on the sprung body (hull) is

        ``F_d = -gain * q``,  ``q = (1 - beta) * v_s + beta * (w_dot - v_u)``,

    realised only where the damper can (``q * s_dot > 0``):

    * ``mode='continuous'``: ``c = clip(gain * q / s_dot, c_min, c_max)`` if ``q s_dot > 0``
      else ``c_min`` (``max(|s_dot|, eps)`` guard as :class:`SkyhookContinuous`);
    * ``mode='on_off'``: ``c = c_max if q * s_dot > 0 else c_min`` (gain not used).

    ``beta = 0`` is the sea-hook proper: the hook is mean sea level, the only absolute vertical
    reference a vessel has; its vertical velocity is zero, so v_s is the inertial hull velocity
    and the law equals the skyhook (but v_s must be drift-free relative to MSL, the estimator's
    job). The hull is *not* hooked to the local surface: that moves with the waves and would
    pass them to the hull. ``beta > 0`` adds the sea-following term, a groundhook whose
    'ground' is the moving sea surface: force ``-gain * (v_u - w_dot)`` on the skid, which
    damps the skid's vertical velocity relative to the surface under it, keeping it on the
    water (trim holding, fewer exits and slams, the intermittent contact of the paper's
    jumping regime). It uses ``sea_velocity`` w_dot, the surface rate seen by the moving skid.

    ``contact_gate=True`` also reads ``sea_elevation`` and ``unsprung_elevation``: for a dry
    skid (keel above the surface) there is no surface to follow, so its beta is set to 0 and
    that suspension reverts to the pure sea-hook.
    """

    name = 'sea_hook'
    optional = ('gain', 'beta', 'mode', 'contact_gate', 'eps')
    spec_defaults = {'gain': None}

    def __init__(self, gain, c_min, c_max, beta=0.0, mode='continuous', contact_gate=False,
                 eps=S_DOT_EPS):
        super().__init__(c_min, c_max)
        if mode not in _MODES:
            raise InputError('SeaHook', 'mode', mode, f'must be one of {", ".join(_MODES)}')
        self.mode = mode
        if gain is None and mode == 'continuous':
            raise InputError('SeaHook', 'gain', None, 'required in continuous mode (N s/m)')
        self.gain = None if gain is None else _param('SeaHook', 'gain', gain, low=0.0,
                                                     unit='N s/m')
        self.beta = _param('SeaHook', 'beta', beta, low=0.0, high=1.0)
        if not isinstance(contact_gate, (bool, np.bool_)):
            raise InputError('SeaHook', 'contact_gate', contact_gate, 'must be true or false')
        self.contact_gate = bool(contact_gate)
        self.eps = _eps('SeaHook', eps)

    def _command(self, state):
        v_s, s_dot = self._need(state, 'sprung_velocity', 'stroke_rate')
        beta = self._per(state, 'beta', self.beta)
        if np.any(beta > 0.0):
            v_u, w_dot = self._need(state, 'unsprung_velocity', 'sea_velocity')
            if self.contact_gate:
                eta, z_u = self._need(state, 'sea_elevation', 'unsprung_elevation')
                beta = np.where(z_u <= eta, beta, 0.0)
            # Three finite terms, each scaled by <= 1: the sum may overflow to +-inf, never NaN.
            with np.errstate(over='ignore'):
                q = (1.0 - beta) * v_s + beta * w_dot - beta * v_u
        else:
            q = v_s
        if self.mode == 'on_off':
            return np.where(_same_sign(q, s_dot), self.c_max, self.c_min)
        return _hook(self.gain, q, s_dot, self.eps)


class EndStopGuard(DamperLaw):
    """A law with an end-stop override: the damper goes hard as a stroke runs into its stop.

    The stroke is predicted ``lookahead`` ahead, ``s_p = s + T s_dot`` (the damper cannot go
    hard at once), and while it moves towards the stop on its side::

        w = clip((s_p - e s_up) / ((1 - e) s_up), 0, 1)     s_dot > 0, upper stop s_up finite
        w = clip((s_p - e s_lo) / ((1 - e) s_lo), 0, 1)     s_dot < 0, lower stop s_lo finite
        c = c_law + w (c_max - c_law)

    (``e`` = ``engage``), ``w = 0`` otherwise: moving away from a stop, or no stop on that
    side. From ``engage`` of the way to a stop the command rises linearly to c_max, and the
    wrapped law is left alone everywhere else, so isolation is traded for stroke only where the
    stroke is about to run out. ``c`` lies between the wrapped law's command and c_max, so in
    range, and the damper still only dissipates. End-stop control of this kind is the usual
    companion of skyhook in semi-active seat suspensions (e.g. McManus, St. Clair, Boileau,
    Boutin and Rakheja, J. Sound Vib. 253 (2002) 313-327).

    With ``arrest_mass`` (m, kg) the rule is instead the least damping that stops the stroke
    in the room left: a mass m moving at v against a viscous force c v alone stops within
    ``m v / c`` (work-energy: ``m dv/dx = -c``), so, with ``d = (s_stop - s_p) sign(s_dot)``
    the room beyond the predicted stroke::

        c = max(c_law, min(m |s_dot| / d, c_max))    moving towards a stop, d > 0
        c = c_max                                     moving towards it, d <= 0

    Held along the way it stops the mass at the stop exactly, and asks for no more than that:
    a damper at c_max on a fast stroke can pass the body more force than the stop would (a
    stiff stop on a light skid). m is the stroke's effective mass: the reduced mass of the two
    bodies for a free skid, more when the water holds the lower body (the spring and the sea's
    force are left out, so m also buys margin). ``engage`` is not used by this rule.

    ``stroke_lower`` < 0 < ``stroke_upper`` are the stroke limits about equilibrium (m; one or
    one per suspension, +-inf for none), as a vessel file's ``stroke_limits``; the bounds are
    the wrapped law's.
    """

    name = 'end_stop_guard'
    optional = ('engage', 'lookahead', 'arrest_mass')

    def __init__(self, law, stroke_lower, stroke_upper, engage=None,
                 lookahead=END_STOP_LOOKAHEAD, arrest_mass=None):
        src = 'EndStopGuard'
        if not isinstance(law, DamperLaw):
            raise InputError(src, 'law', type(law).__name__, 'must be a DamperLaw')
        self.law = law
        if arrest_mass is not None and engage is not None:
            raise InputError(src, 'engage', engage, 'not with arrest_mass (the arrest rule '
                             'has no engage fraction): give one of the two')
        self.arrest_mass = None if arrest_mass is None else require_range(
            src, 'arrest_mass', arrest_mass, low=0.0, low_inclusive=False, unit='kg')
        self.engage = require_range(src, 'engage', END_STOP_ENGAGE if engage is None
                                    else engage, low=0.0, high=1.0, high_inclusive=False)
        self.lookahead = require_range(src, 'lookahead', lookahead, low=0.0, unit='s')
        self.stroke_lower = _limits(src, 'stroke_lower', stroke_lower, -1.0)
        self.stroke_upper = _limits(src, 'stroke_upper', stroke_upper, 1.0)
        super().__init__(law.c_min, law.c_max)

    def _command(self, state):
        c = self.law.command(state)
        s, s_dot = state.stroke, state.stroke_rate
        # The stop the stroke moves towards (none at rest, or where that side has none).
        stop = np.where(s_dot > 0.0, self.stroke_upper,
                        np.where(s_dot < 0.0, self.stroke_lower, np.inf))
        has_stop = np.isfinite(stop)
        c_max = np.broadcast_to(self.c_max, (state.n,))
        with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
            predicted = s + self.lookahead * s_dot
            if self.arrest_mass is not None:
                room = (np.where(has_stop, stop, 0.0) - predicted) * np.sign(s_dot)
                need = np.where(room > 0.0, self.arrest_mass * np.abs(s_dot) / room, np.inf)
                # An overflowing room or rate (s_dot near 1e308) needs all the damper has.
                need = np.nan_to_num(need, nan=np.inf)
                return np.where(has_stop, np.maximum(c, np.minimum(need, c_max)), c)
            # (s_p / stop - e) / (1 - e): the share of the last (1 - e) of the way used.
            share = predicted / np.where(has_stop, stop, 1.0)
            w = np.where(has_stop, (share - self.engage) / (1.0 - self.engage), 0.0)
            # An overflowing prediction (s_dot near 1e308) is as far past the stop as it gets.
            w = np.clip(np.nan_to_num(w, nan=1.0, posinf=1.0), 0.0, 1.0)
            return c + w * (c_max - c)

    def __repr__(self):
        rule = (f'engage={self.engage!r}' if self.arrest_mass is None
                else f'arrest_mass={self.arrest_mass!r}')
        return (f'EndStopGuard({self.law!r}, {rule}, '
                f'lookahead={self.lookahead!r}, stroke_lower={self.stroke_lower!r}, '
                f'stroke_upper={self.stroke_upper!r})')


# --------------------------------------------------------------------------------------------
# Damper bandwidth
# --------------------------------------------------------------------------------------------

class DamperActuator:
    """First-order damper bandwidth: ``tau * dc/dt = clip(c_cmd) - c``, per suspension.

    ``update(c_cmd, dt)`` holds the command over the step (zero-order hold) and integrates
    exactly, ``c <- c_cmd + (c - c_cmd) * exp(-dt / tau)``, so the step response reaches
    ``1 - 1/e = 63.2 %`` at ``t = tau`` whatever dt. ``tau`` (s, >= 0, 0 = ideal damper) or
    ``bandwidth_hz`` (-3 dB frequency, ``tau = 1 / (2 pi f)``) are scalars or per-suspension
    arrays; the command is clipped to ``[c_min, c_max]`` first, so c stays in range. The initial
    coefficient ``c0`` defaults to ``c_min``.
    """

    def __init__(self, tau=None, c_min=0.0, c_max=None, bandwidth_hz=None, c0=None):
        src = 'DamperActuator'
        if (tau is None) == (bandwidth_hz is None):
            raise InputError(src, 'tau' if tau is None else 'bandwidth_hz',
                             tau if bandwidth_hz is None else bandwidth_hz,
                             'give exactly one of tau (s) >= 0 or bandwidth_hz (Hz) > 0')
        if tau is not None:
            self.tau = _param(src, 'tau', tau, low=0.0, unit='s')
        else:
            f = _param(src, 'bandwidth_hz', bandwidth_hz, low=0.0, low_inclusive=False,
                       unit='Hz')
            self.tau = 1.0 / (2.0 * np.pi * f)
        self.c_min, self.c_max = _bounds(src, c_min, c_max)
        self.c0 = None
        self.c = None
        self.period_mean = None
        self.reset(c0)

    @classmethod
    def from_bandwidth(cls, bandwidth_hz, c_min, c_max, c0=None):
        """Build the actuator from its -3 dB bandwidth (Hz)."""
        return cls(c_min=c_min, c_max=c_max, bandwidth_hz=bandwidth_hz, c0=c0)

    def reset(self, c0=None):
        """Forget the state; the next update starts from ``c0`` (default: the constructor's)."""
        if c0 is not None:
            c0 = _param('DamperActuator', 'c0', c0, low=0.0, unit='N s/m')
            if np.any(c0 < self.c_min) or np.any(c0 > self.c_max):
                raise InputError('DamperActuator', 'c0', c0, 'must lie in [c_min, c_max]')
            self.c0 = c0
        self.c = None

    def update(self, c_cmd, dt):
        """Advance by ``dt`` (s) under the command ``c_cmd``; return the actual c (N s/m)."""
        src = 'DamperActuator'
        c_cmd = _finite_vector(src, 'c_cmd', c_cmd)
        dt = require_range(src, 'dt', dt, low=0.0, unit='s')
        try:
            shape = np.broadcast_shapes(c_cmd.shape, np.shape(self.tau), np.shape(self.c_min),
                                        np.shape(self.c_max), np.shape(self.c0))
        except ValueError:
            raise InputError(src, 'c_cmd', c_cmd.shape,
                             'must have one entry per suspension of tau, c_min, c_max, c0'
                             ) from None
        c_cmd = np.clip(np.broadcast_to(c_cmd, shape), self.c_min, self.c_max)
        if self.c is None:
            start = self.c_min if self.c0 is None else self.c0
            self.c = np.clip(np.broadcast_to(start, shape), self.c_min, self.c_max).astype(float)
        elif self.c.shape != shape:
            raise InputError(src, 'c_cmd', c_cmd.shape,
                             f'must keep the shape of the first command {self.c.shape}')
        tau = np.broadcast_to(self.tau, shape)
        lagged = tau > 0.0
        tau_or_1 = np.where(lagged, tau, 1.0)
        with np.errstate(divide='ignore', over='ignore'):
            decay = np.where(lagged, np.exp(-dt / tau_or_1), 0.0)
        # Mean of c over the step: c_cmd + (c - c_cmd) (tau / dt) (1 - exp(-dt / tau)); a step of
        # 0 leaves c as it is, an ideal damper (tau 0) is at the command.
        share = np.where(lagged, tau_or_1 / dt * (1.0 - decay) if dt > 0.0 else 1.0, 0.0)
        self.period_mean = np.clip(c_cmd + (self.c - c_cmd) * share, self.c_min, self.c_max)
        self.c = np.clip(c_cmd + (self.c - c_cmd) * decay, self.c_min, self.c_max)
        return self.c.copy()

    def hold(self, c_cmd, dt):
        """Advance by ``dt`` (s) under ``c_cmd`` like :meth:`update`, and return the damping a
        plant holding one value over that step applies: the lag's *mean* over it. The value at
        the step's end (``update``'s) runs half a step ahead of the lag: after a step command
        at 5 ms steps and tau 10.6 ms (15 Hz) it is 37.6 % of the way on, the mean 20.2 %
        (a 15 Hz damper then acts like a 20 Hz one)."""
        self.update(c_cmd, dt)
        return self.period_mean.copy()


# --------------------------------------------------------------------------------------------
# Factory
# --------------------------------------------------------------------------------------------

LAWS = {cls.name: cls for cls in (Passive, SkyhookOnOff, SkyhookContinuous, GroundhookOnOff,
                                  GroundhookContinuous, HybridSkyGround, ADD, MixedSkyhookADD,
                                  ClippedOptimal, SeaHook)}


def make_law(spec, c_min, c_max, source='damper law', stroke_limits=None):
    """Build a law from a plain dict, e.g. ``{'law': 'skyhook_continuous', 'c_sky': 900.0}``.

    ``spec['law']`` is one of :data:`LAWS`; the other keys are the law's constructor parameters
    (its ``required`` and ``optional``); ``c_min``/``c_max`` come from the damper and are not
    spec keys. ``end_stop_guard`` (a mapping of EndStopGuard's ``engage`` or ``arrest_mass``,
    and ``lookahead``, or
    true for its defaults; false or absent: none) wraps the law in :class:`EndStopGuard`, with
    ``stroke_limits`` = (lower, upper) from the vessel (``VesselModel.sus_lower_limit`` /
    ``sus_upper_limit``). An unknown law, an unknown or missing key and an out-of-range value
    raise :class:`InputError` naming ``source`` and the field.
    """
    if not isinstance(spec, Mapping):
        raise InputError(source, 'spec', spec, "must be a mapping with a 'law' key")
    names = ', '.join(sorted(LAWS))
    law = spec.get('law')
    if not isinstance(law, str) or law not in LAWS:
        raise InputError(source, 'law', law, f'must be one of {names}')
    cls = LAWS[law]
    params = {key: value for key, value in spec.items() if key != 'law'}
    guard = params.pop('end_stop_guard', None)
    if guard is not None and guard is not False:
        inner = make_law({'law': law, **params}, c_min, c_max, source)
        return _guarded(inner, guard, stroke_limits, source)
    allowed = cls.required + cls.optional
    for key in params:
        if key not in allowed:
            raise InputError(source, key, params[key],
                             f'unknown parameter of law {law!r}; allowed: '
                             f'{", ".join(allowed) or "none"}')
    for key in cls.required:
        if key not in params:
            raise InputError(source, key, None, f'required by law {law!r}')
    try:
        return cls(c_min=c_min, c_max=c_max, **{**cls.spec_defaults, **params})
    except InputError as error:
        raise InputError(source, error.field, error.value, error.allowed) from None


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------

def _guarded(inner, guard, stroke_limits, source):
    """EndStopGuard of ``inner`` from a spec's ``end_stop_guard`` value (see make_law)."""
    allowed = ("must be true (the defaults) or a mapping of 'engage' (0 <= e < 1) or "
               "'arrest_mass' (kg > 0), and 'lookahead' (s >= 0)")
    if guard is True:
        guard = {}
    if not isinstance(guard, Mapping):
        raise InputError(source, 'end_stop_guard', guard, allowed)
    for key in guard:
        if key not in EndStopGuard.optional:
            raise InputError(source, f'end_stop_guard.{key}', guard[key], allowed)
    if stroke_limits is None:
        raise InputError(source, 'end_stop_guard', dict(guard),
                         "needs the suspensions' stroke limits (make_law's stroke_limits)")
    lower, upper = stroke_limits
    try:
        return EndStopGuard(inner, lower, upper, **guard)
    except InputError as error:
        field = error.field if error.field.startswith('stroke') else \
            f'end_stop_guard.{error.field}'
        raise InputError(source, field, error.value, error.allowed) from None


def _limits(source, field, value, sign):
    """Stroke limits on one side of equilibrium: one or per-suspension values of ``sign``
    (``-1``: below 0, ``1``: above 0), infinite for no stop; NaN refused."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(source, field, value, 'must be a number or a 1-D array (m)') from None
    if array.ndim > 1 or array.size == 0 or np.any(np.isnan(array)) \
            or np.any(array * sign <= 0.0):
        side = 'below' if sign < 0 else 'above'
        raise InputError(source, field, value, f'must be {side} 0 (m, about equilibrium; '
                         f'{"-" if sign < 0 else "+"}inf for no stop), one or one per '
                         'suspension')
    return array if array.ndim else float(array)


def _same_sign(a, b):
    """Return ``a * b > 0`` from the signs (no underflow to 0, no overflow)."""
    return ((a > 0.0) & (b > 0.0)) | ((a < 0.0) & (b < 0.0))


def _hook(gain, v, s_dot, eps):
    """Return ``gain * v / s_dot`` where ``v * s_dot > 0`` and ``gain > 0``, else 0.

    Computed as ``gain * |v| / max(|s_dot|, eps)``: >= 0, at worst +inf (then clipped to
    c_max), never NaN (a zero gain gives 0, not 0 * inf); sums of such terms stay NaN-free.
    """
    gain = np.asarray(gain, dtype=float)
    active = _same_sign(v, s_dot) & (gain > 0.0)
    with np.errstate(over='ignore', divide='ignore', invalid='ignore'):
        ratio = gain * (np.abs(v) / np.maximum(np.abs(s_dot), eps))
    return np.where(active, ratio, 0.0)


def _finite_vector(source, field, value):
    """Return value as a finite 1-D float array, else raise InputError."""
    try:
        array = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError, OverflowError):   # OverflowError: an int beyond float range
        raise InputError(source, field, value, 'must be a 1-D array of finite numbers') from None
    if array.ndim != 1:
        raise InputError(source, field, array.shape, 'must be a 1-D array of finite numbers')
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise InputError(source, f'{field}[{bad[0]}]', float(array[bad[0]]), 'must be finite')
    return array


def _param(source, field, value, low=None, high=None, low_inclusive=True, unit=''):
    """Return a scalar (float) or per-suspension (1-D array) parameter checked for range."""
    if np.ndim(value) == 0 or isinstance(value, (str, bytes)):
        return require_range(source, field, value, low=low, high=high,
                             low_inclusive=low_inclusive, unit=unit)
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(source, field, value, 'must be a number or a 1-D array') from None
    if array.ndim != 1 or array.size == 0:
        raise InputError(source, field, value, 'must be a number or a 1-D array')
    for i, item in enumerate(value):
        require_range(source, f'{field}[{i}]', item, low=low, high=high,
                      low_inclusive=low_inclusive, unit=unit)
    return array


def _bounds(source, c_min, c_max):
    """Return c_min, c_max checked: finite, 0 <= c_min <= c_max (scalars or 1-D arrays)."""
    if c_max is None:
        raise InputError(source, 'c_max', None, 'required: a finite number >= c_min (N s/m)')
    low = _param(source, 'c_min', c_min, low=0.0, unit='N s/m')
    high = _param(source, 'c_max', c_max, low=0.0, unit='N s/m')
    try:
        below = np.any(high < low)
    except ValueError:
        raise InputError(source, 'c_max', np.shape(high),
                         f'must broadcast with c_min {np.shape(low)}') from None
    if below:
        raise InputError(source, 'c_max', c_max, f'must be >= c_min = {c_min!r} (N s/m)')
    return low, high


def _eps(source, eps):
    return require_range(source, 'eps', eps, low=0.0, low_inclusive=False, unit='m/s')


def _matrix(source, field, value):
    """Return value as a finite 2-D float array (a scalar or vector becomes a column)."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(source, field, value, 'must be a matrix of finite numbers') from None
    if array.ndim < 2:
        array = array.reshape(-1, 1) if array.ndim == 1 else array.reshape(1, 1)
    if array.ndim != 2 or array.size == 0 or not np.all(np.isfinite(array)):
        raise InputError(source, field, value, 'must be a matrix of finite numbers')
    return array
