"""The best any semi-active damper could do on one record: a non-causal, full-preview bound.

Problem
-------
For a vessel model and an input record (``u``, ``u'`` at the internal step), find the damping
schedule ``c_i(t)``, piecewise constant over control periods (by default the scenario's, 5 ms),
``c_min,i <= c_i <= c_max,i`` per suspension, that minimises

    J(c) = mean_{t >= since} a_c(t)^2  +  P(stroke)

with ``a_c`` the vertical acceleration of the cabin's cg (what ``closed_loop.figures`` reports
as ``accel_rms``, here at every internal step) and ``P`` an exterior quadratic penalty on any
suspension stroke beyond ``limit - stroke_margin`` (default 1 mm inside the end stop), weighted
so that a schedule that reaches a stop is worse than any that does not. The end stops and the
lift-off contacts are in the model as the core has them; the penalty keeps the optimum off the
stops, so it has no more end-stop hits than a passive setting with none (the rule of
``bench/bench_control.py``); :func:`semi_active_bound` raises the weight and re-optimises if the
verification run still counts hits.

A semi-active damper can only choose how hard it resists the stroke rate
(``f = -c s'``, ``c`` in the box); this is the set every causal law of ``damper_laws`` lives in
(skyhook, Karnopp et al. 1974; groundhook; hybrid; clipped optimal, Butsuen 1989), so the
optimum over it, with the whole record known in advance, bounds what any of them can reach on
that record (Tseng & Hedrick 1994, "Optimal semi-active suspensions for automotive vehicles:
the 1/4 car model", pose the same bilinear open-loop problem). The closed loop's 15 Hz damper
lag (``closed_loop.DamperActuator``) is left out: every lagged schedule is also a schedule
here, so leaving it out can only make the bound better, and it stays a bound.

Forward model and gradient
--------------------------
The forward model is the core's own stepping (``integrators.Integrator``, method 'exact': the
LTI part by the first-order-hold matrix exponential, the element forces by ETD2RK), reproduced
step for step: semi-active damping ``-(c - c_nom) s'``, end stops and lift-off contacts. Each
of those forces is affine in the stroke and stroke rate once its mode is known (stop touching
or not, contact wet and pushing or not), so one step is ``x[k+1] = Phi_k x[k] + psi_k`` with
``Phi_k`` built from the modes at ``x[k]`` and at the predictor. The modes are guessed (from the
previous evaluation), the affine recursion run in chunks, and each chunk checked against the
modes its own states give; a step whose guess was wrong is rebuilt and the chunk re-run from
it, so the result is the core's trajectory (to rounding; the tests check 1e-9).

The gradient is the discrete adjoint of that recursion (Bryson & Ho 1975, ch. 2; the modes are
locally constant, so it is exact almost everywhere): ``lambda_k = dJ/dx_k + Phi_k^T
lambda_{k+1}`` and ``dJ/dc`` from ``lambda_{k+1} . d x_{k+1}/d c`` per step, one backward pass.
The box-constrained minimisation is scipy's L-BFGS-B on ``theta = (c - c_min)/(c_max - c_min)``.

Limits
------
* Non-convex (bilinear in c and the state; lift-off and stops make it non-smooth at mode
  switches): a local optimum. :func:`semi_active_bound` starts from several schedules (best
  passive, c_min, c_max, the causal laws' own recorded schedules) and keeps the best; a start
  from a law's schedule can only improve on that law, so the bound is never worse than any law
  given as a start.
* Piecewise constant over the control period: a finer schedule could do slightly better.
* Record-specific: a bound for this record and this model (no sensor noise, no estimator).
* Reference speed only (no speed programme), no radiation-memory states (the core's stepping
  does not carry them either).
"""
import dataclasses
import time

import numpy as np
import scipy.optimize

from sealab_ros.core import closed_loop as cl
from sealab_ros.core.errors import InputError
from sealab_ros.core.integrators import Integrator
from sealab_ros.core.simulate import simulate

SOURCE = 'semi_active_bound'
#: Stroke kept this far inside each end stop by the penalty (m).
DEFAULT_STROKE_MARGIN = 1e-3
#: Penalty weight relative to the reference mean square, per (margin)^2 of overshoot.
DEFAULT_STROKE_WEIGHT = 1e3
#: Steps per chunk of the affine recursion between mode checks.
CHUNK = 256

# Element modes: a contact pushes (1) or carries no force (0); a suspension's stop is off (0),
# the upper stop pushes (1) or the lower stop pushes (2).
OFF, ON, LOWER = 0, 1, 2


@dataclasses.dataclass
class Trajectory:
    """A forward run of one schedule at the internal step."""

    x: np.ndarray            # (N, 2n) states
    pred: np.ndarray         # (N-1, 2n) ETD2RK predictors
    force: np.ndarray        # (N, n_f) element forces beyond the LTI part (sample's damping)
    accel: np.ndarray        # (N,) cabin-cg vertical acceleration
    stroke: np.ndarray       # (N, n_s)
    mode_k: np.ndarray       # (N, n_f) element modes at each state
    mode_p: np.ndarray       # (N-1, n_f) element modes at each predictor
    dc: np.ndarray           # (N, n_s) damping minus nominal at each sample
    Phi: np.ndarray          # (N-1, 2n, 2n) step matrices x[k+1] = Phi x[k] + psi
    LR_p: np.ndarray         # (N-1, n_f, 2n) element-force rows at the predictors
    rebuilt_steps: int       # steps whose guessed modes were wrong (cost diagnostic)


@dataclasses.dataclass
class BoundResult:
    """The best schedule found and how each start fared."""

    schedule: np.ndarray       # (n_blocks, n_s) damping per control period (N s/m)
    accel_rms: float           # optimiser's figure (every internal step after since)
    figures: object            # closed_loop.Figures of the core's re-simulation
    core_accel_rms_full: float  # the core's re-simulation at every internal step
    forward_mismatch: float    # max |a_core - a_optimiser| / rms(a) over the record
    start: str                 # which start gave it
    starts: dict               # name -> dict(initial_rms, final_rms, iterations, seconds)
    period: float              # control period of the schedule (s)
    stroke_weight: float


def _check_record(model, t, u, ud):
    t = np.asarray(t, float)
    u = np.asarray(u, float).reshape(len(t), -1)
    ud = np.asarray(ud, float).reshape(len(t), -1)
    if u.shape[1] != model.n_inputs or ud.shape != u.shape:
        raise InputError(SOURCE, 'inputs', u.shape,
                         f'must be (len(t), {model.n_inputs}) for {model.input_labels}')
    if len(t) < 3:
        raise InputError(SOURCE, 't', len(t), 'must hold at least 3 samples')
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(ud))):
        raise InputError(SOURCE, 'inputs', 'NaN or inf', 'must be finite')
    if model.n_suspensions == 0:
        raise InputError(SOURCE, 'model', model.name, 'must have at least one suspension')
    return t, u, ud


class ScheduleProblem:
    """Forward model, objective and adjoint gradient of one (model, record, window)."""

    def __init__(self, model, t, u, ud, since, control_every, stroke_margin=DEFAULT_STROKE_MARGIN,
                 stroke_weight=DEFAULT_STROKE_WEIGHT, reference_ms=None):
        t, u, ud = _check_record(model, t, u, ud)
        dt = float(t[1] - t[0])
        if not np.allclose(np.diff(t), dt, rtol=1e-6, atol=1e-12):
            raise InputError(SOURCE, 't', 'non-uniform', 'must be uniform (the internal step)')
        if not (isinstance(control_every, (int, np.integer)) and control_every >= 1):
            raise InputError(SOURCE, 'control_every', control_every,
                             'must be an integer >= 1 (internal steps per control period)')
        if not (np.isfinite(stroke_margin) and stroke_margin >= 0.0):
            raise InputError(SOURCE, 'stroke_margin', stroke_margin, 'must be >= 0 (m)')
        if not (np.isfinite(stroke_weight) and stroke_weight >= 0.0):
            raise InputError(SOURCE, 'stroke_weight', stroke_weight, 'must be >= 0')
        self.window = t >= since
        if not np.any(self.window):
            raise InputError(SOURCE, 'since', since, f'must be before the record ends '
                             f'({t[-1]:g} s)')
        m = model
        self.model, self.t, self.u, self.ud, self.dt = m, t, u, ud, dt
        self.since = float(since)
        self.control_every = int(control_every)
        self.n_steps = len(t) - 1
        self.n_blocks = -(-self.n_steps // self.control_every)
        # Block of each sample; the last sample keeps the last block's damping (as simulate).
        self.block = np.minimum(np.arange(len(t)) // self.control_every, self.n_blocks - 1)
        self.c_min, self.c_max, self.c_nom = m.sus_c_min, m.sus_c_max, m.sus_c
        integ = Integrator(m, dt, 'exact')
        self.integrator = integ
        n, n_s, n_c = m.n, m.n_suspensions, len(m.contact_names)
        self.n, self.n_s, self.n_c, self.n_f = n, n_s, n_c, n_s + n_c
        force_rows = np.vstack([m.sus_G, m.con_G])                    # (n_f, n)
        self.Rs = np.hstack([force_rows, np.zeros_like(force_rows)])  # strokes from x
        self.Rr = np.hstack([np.zeros_like(force_rows), force_rows])  # stroke rates from x
        self.us = u @ np.vstack([m.sus_H, m.con_H]).T                 # input part of strokes
        self.ur = ud @ np.vstack([m.sus_H, m.con_H]).T
        self.Ad = integ.Ad
        self.BsF = integ.Bsum @ force_rows.T                          # (2n, n_f)
        self.B1F = integ.Bd1 @ force_rows.T
        Qlin = integ.linear_forces(u, ud)
        self.drive = Qlin[:-1] @ integ.Bd0.T + Qlin[1:] @ integ.Bd1.T
        cabin = m.spec.body(m.spec.cabin)
        h = m.point_kinematics(cabin.name, cabin.cg).vertical_q
        hM = h @ m.M_inv
        self.accel_x = -np.concatenate([hM @ m.K, hM @ m.C])          # a_c = alpha + this.x
        self.accel_f = hM @ force_rows.T                              # + this.f
        self.accel_lin = Qlin @ hM
        # Mode tables: (stroke gain, rate gain, constant) of each element per mode.
        nl = integ.nonlinear
        k_now = m.con_k0 + m.con_k_u2 * m.reference_speed ** 2
        c_now = m.con_c0 + m.con_c_u * m.reference_speed
        self.gain_s = np.zeros((3, self.n_f))
        self.gain_r = np.zeros((3, self.n_f))
        self.const = np.zeros((3, self.n_f))
        finite_up = np.isfinite(m.sus_upper_limit)
        finite_lo = np.isfinite(m.sus_lower_limit)
        up = np.where(finite_up, m.sus_upper_limit, 0.0)
        lo = np.where(finite_lo, m.sus_lower_limit, 0.0)
        for mode, limit in ((ON, up), (LOWER, lo)):
            self.gain_s[mode, :n_s] = -m.sus_stop_k
            self.gain_r[mode, :n_s] = -m.sus_stop_c
            self.const[mode, :n_s] = m.sus_stop_k * limit
        # Contact force beyond the linear part: actual (mode) - (preload - k_ref s - c_ref s').
        for mode in (OFF, ON):
            on = float(mode == ON)
            self.gain_s[mode, n_s:] = nl.k_ref - on * k_now
            self.gain_r[mode, n_s:] = nl.c_ref - on * c_now
            self.const[mode, n_s:] = on * k_now * m.con_immersion - m.con_preload
        self._k_now, self._c_now = k_now, c_now
        self.has_stops = bool(np.any(finite_up | finite_lo))
        self.stroke_allowed_up = np.where(finite_up, m.sus_upper_limit - stroke_margin, np.inf)
        self.stroke_allowed_lo = np.where(finite_lo, m.sus_lower_limit + stroke_margin, -np.inf)
        self.stroke_margin = float(stroke_margin)
        self.stroke_weight = float(stroke_weight)
        self.n_window = int(self.window.sum())
        self._mode_guess = None
        if reference_ms is None:
            traj = self.forward(np.broadcast_to(self.c_nom, (self.n_blocks, n_s)))
            reference_ms = float(np.mean(traj.accel[self.window] ** 2))
        self.reference_ms = max(float(reference_ms), 1e-300)

    # ------------------------------------------------------------------ modes
    def modes(self, s, r):
        """Element modes (..., n_f) at strokes ``s`` and rates ``r`` (..., n_f), as the core."""
        m, n_s = self.model, self.n_s
        mode = np.zeros(s.shape, np.int8)
        if self.has_stops:
            ss, rs = s[..., :n_s], r[..., :n_s]
            with np.errstate(invalid='ignore'):
                over = ss - m.sus_upper_limit
                under = ss - m.sus_lower_limit
                high = (over > 0.0) & (-m.sus_stop_k * over - m.sus_stop_c * rs < 0.0)
                low = (under < 0.0) & (-m.sus_stop_k * under - m.sus_stop_c * rs > 0.0)
            mode[..., :n_s] = np.where(high, ON, np.where(low, LOWER, OFF))
        if self.n_c:
            sc, rc = s[..., n_s:], r[..., n_s:]
            immersion = m.con_immersion - sc
            total = self._k_now * immersion - self._c_now * rc
            pushing = np.where(m.con_lift_off, (immersion > 0.0) & (total > 0.0), True)
            mode[..., n_s:] = pushing
        return mode

    def _gains(self, mode, dc):
        """(stroke gain, rate gain, constant) (..., n_f) for modes and damping offsets."""
        cols = np.arange(self.n_f)
        gs = self.gain_s[mode, cols]
        gr = self.gain_r[mode, cols].copy()
        gr[..., :self.n_s] -= dc
        return gs, gr, self.const[mode, cols]

    def _affine(self, k, mode_k, mode_p, dc, want_phi=True):
        """(Phi, psi, LR_k, LR_p) of steps ``k`` (array) with the given modes.

        Phi depends only on (damping, modes), which repeat over a control period: it is built
        once per distinct combination.
        """
        gs_k, gr_k, c_k = self._gains(mode_k, dc)
        gs_p, gr_p, c_p = self._gains(mode_p, dc)
        LR_k = gs_k[:, :, None] * self.Rs + gr_k[:, :, None] * self.Rr
        LR_p = gs_p[:, :, None] * self.Rs + gr_p[:, :, None] * self.Rr
        g_k = gs_k * self.us[k] + gr_k * self.ur[k] + c_k
        g_p = gs_p * self.us[k + 1] + gr_p * self.ur[k + 1] + c_p
        # x+ = y + B1F (LR_p y + g_p - f_k), y = pred = Ad x + drive + BsF f_k, f_k = LR_k x + g_k
        y = self.drive[k] + g_k @ self.BsF.T
        psi = y + (np.einsum('kfj,kj->kf', LR_p, y) + g_p - g_k) @ self.B1F.T
        if not want_phi:
            return None, psi, LR_k, LR_p
        key = np.hstack([dc, mode_k, mode_p])
        new = np.ones(len(key), bool)
        new[1:] = np.any(key[1:] != key[:-1], axis=1)
        first = np.flatnonzero(new)
        Lk, Lp = LR_k[first], LR_p[first]
        Y = self.Ad + self.BsF @ Lk                                       # d pred / d x
        Phi = (Y + self.B1F @ (Lp @ Y - Lk))[np.cumsum(new) - 1]
        return Phi, psi, LR_k, LR_p

    # ------------------------------------------------------------------ forward
    def check_schedule(self, schedule):
        c = np.asarray(schedule, float)
        if c.shape != (self.n_blocks, self.n_s) or not np.all(np.isfinite(c)):
            raise InputError(SOURCE, 'schedule', c.shape,
                             f'must be ({self.n_blocks}, {self.n_s}) finite damping values')
        return np.clip(c, self.c_min, self.c_max)

    def forward(self, schedule):
        """The core's ETD2RK trajectory for a damping schedule (n_blocks, n_s)."""
        c = self.check_schedule(schedule)
        dc = (c - self.c_nom)[self.block]                          # (N, n_s)
        N, n_s = len(self.t), self.n_s
        steps = np.arange(N - 1)
        if self._mode_guess is None:
            mode_k = np.ones((N, self.n_f), np.int8)
            mode_k[:, :n_s] = OFF
            mode_p = mode_k[:-1].copy()
        else:
            mode_k, mode_p = (a.copy() for a in self._mode_guess)
        Phi, psi, _, LR_p = self._affine(steps, mode_k[:-1], mode_p, dc[:-1])
        x = np.empty((N, 2 * self.n))
        x[0] = 0.0
        k0 = 0
        rebuilt = 0
        while k0 < N - 1:
            k1 = min(k0 + CHUNK, N - 1)
            xk = x[k0]
            for k in range(k0, k1):
                xk = Phi[k].dot(xk)
                xk += psi[k]
                x[k + 1] = xk
            # The modes the states of this chunk really give.
            ks = np.arange(k0, k1)
            true_k, true_p, _ = self._true_modes(x, ks, dc)
            bad = np.any(true_k != mode_k[ks], axis=1) | np.any(true_p != mode_p[ks], axis=1)
            if not np.any(bad):
                k0 = k1
                continue
            j = k0 + int(np.argmax(bad))
            # Step j is exact once rebuilt from its own state; the rest of the chunk guesses
            # the modes the (slightly wrong) states gave, and is checked again.
            rest = np.arange(j, k1)
            mode_k[rest], mode_p[rest] = true_k[j - k0:], true_p[j - k0:]
            Phi[rest], psi[rest], *_ = self._affine(rest, mode_k[rest], mode_p[rest], dc[rest])
            rebuilt += 1
            k0 = j
        s_last = self.Rs @ x[-1] + self.us[-1]
        r_last = self.Rr @ x[-1] + self.ur[-1]
        mode_k[-1] = self.modes(s_last, r_last)
        self._mode_guess = (mode_k.copy(), mode_p.copy())
        gs, gr, cst = self._gains(mode_k, dc)
        s_all = x @ self.Rs.T + self.us
        r_all = x @ self.Rr.T + self.ur
        force = gs * s_all + gr * r_all + cst
        accel = self.accel_lin + x @ self.accel_x + force @ self.accel_f
        pred = self._predictors(x, steps, mode_k[:-1], dc[:-1])
        if rebuilt:
            Phi, _, _, LR_p = self._affine(steps, mode_k[:-1], mode_p, dc[:-1])
        return Trajectory(x=x, pred=pred, force=force, accel=accel, stroke=s_all[:, :n_s],
                          mode_k=mode_k, mode_p=mode_p, dc=dc, Phi=Phi, LR_p=LR_p,
                          rebuilt_steps=rebuilt)

    def _predictors(self, x, ks, mode_k, dc):
        gs, gr, cst = self._gains(mode_k, dc)
        s = x[ks] @ self.Rs.T + self.us[ks]
        r = x[ks] @ self.Rr.T + self.ur[ks]
        f = gs * s + gr * r + cst
        return x[ks] @ self.Ad.T + self.drive[ks] + f @ self.BsF.T

    def _true_modes(self, x, ks, dc):
        s = x[ks] @ self.Rs.T + self.us[ks]
        r = x[ks] @ self.Rr.T + self.ur[ks]
        mk = self.modes(s, r)
        pred = self._predictors(x, ks, mk, dc[ks])
        sp = pred @ self.Rs.T + self.us[ks + 1]
        rp = pred @ self.Rr.T + self.ur[ks + 1]
        return mk, self.modes(sp, rp), pred

    # ------------------------------------------------------------------ objective
    def cost_terms(self, traj):
        """(mean-square cabin a_z in the window, stroke penalty) of a trajectory."""
        ms = float(np.mean(traj.accel[self.window] ** 2))
        over = self._overshoot(traj.stroke)
        pen = self.stroke_weight * self.reference_ms * float(np.sum(over ** 2)) / (
            self.n_window * max(self.stroke_margin, 1e-3) ** 2)
        return ms, pen

    def _overshoot(self, stroke):
        return np.maximum(stroke - self.stroke_allowed_up, 0.0) + np.minimum(
            stroke - self.stroke_allowed_lo, 0.0)

    def objective(self, schedule):
        """(J / reference_ms, dJ/dc / reference_ms (n_blocks, n_s), trajectory)."""
        traj = self.forward(schedule)
        ms, pen = self.cost_terms(traj)
        N, n2, n_s = len(self.t), 2 * self.n, self.n_s
        # dJ/dx_k (explicit) and dJ/d(dc at sample k) (explicit, via the sample's force).
        z = np.where(self.window, traj.accel, 0.0) * (2.0 / self.n_window)
        gs, gr, _ = self._gains(traj.mode_k, traj.dc)
        LR_all = gs[:, :, None] * self.Rs + gr[:, :, None] * self.Rr     # (N, n_f, 2n)
        dJdx = z[:, None] * (self.accel_x + self.accel_f @ LR_all)
        rate_k = traj.x @ self.Rr[:n_s].T + self.ur[:, :n_s]              # (N, n_s)
        dJdc = -z[:, None] * self.accel_f[:n_s] * rate_k
        over = self._overshoot(traj.stroke)
        if np.any(over):
            scale = 2.0 * self.stroke_weight * self.reference_ms / (
                self.n_window * max(self.stroke_margin, 1e-3) ** 2)
            dJdx += (scale * over) @ self.Rs[:n_s]
        Phi, LR_p = traj.Phi, traj.LR_p
        lam = np.empty((N, n2))
        lam[-1] = dJdx[-1]
        PhiT = np.ascontiguousarray(np.swapaxes(Phi, 1, 2))
        for k in range(N - 2, -1, -1):
            lam[k] = dJdx[k] + PhiT[k] @ lam[k + 1]
        mu = lam[1:]                                                    # lambda_{k+1}
        b1mu = mu @ self.B1F                                            # (N-1, n_f)
        w = mu + np.einsum('kfj,kf->kj', LR_p, b1mu)                    # (I + B1F LR_p)^T mu
        rate_p = traj.pred @ self.Rr[:n_s].T + self.ur[1:, :n_s]
        step_grad = -rate_k[:-1] * (w @ self.BsF[:, :n_s]) + b1mu[:, :n_s] * (
            rate_k[:-1] - rate_p)
        dJdc[:-1] += step_grad
        grad = np.zeros((self.n_blocks, n_s))
        np.add.at(grad, self.block, dJdc)
        return (ms + pen) / self.reference_ms, grad / self.reference_ms, traj

    # ------------------------------------------------------------------ figures
    def end_stop_hits(self, traj):
        """Contacts with a stop, counted like simulate() (every internal step)."""
        m = self.model
        s = traj.stroke
        active = (s > m.sus_upper_limit) | (s < m.sus_lower_limit)
        return int(np.sum(active[1:] & ~active[:-1]) + np.sum(active[0]))


def optimise_schedule(problem, initial, maxiter=200, tolerance=1e-10):
    """L-BFGS-B from ``initial`` (n_blocks, n_s); returns (schedule, info dict)."""
    span = problem.c_max - problem.c_min
    if np.any(span <= 0):
        raise InputError(SOURCE, 'damping range', (problem.c_min, problem.c_max),
                         'must have c_max > c_min on every suspension')
    c0 = problem.check_schedule(initial)
    theta0 = ((c0 - problem.c_min) / span).ravel()
    shape = c0.shape
    history = []

    def fun(theta):
        c = problem.c_min + theta.reshape(shape) * span
        J, g, _ = problem.objective(c)
        history.append(J)
        return J, (g * span).ravel()

    start = time.perf_counter()
    J0 = fun(theta0)[0]
    res = scipy.optimize.minimize(fun, theta0, jac=True, method='L-BFGS-B',
                                  bounds=[(0.0, 1.0)] * theta0.size,
                                  options={'maxiter': int(maxiter), 'ftol': tolerance,
                                           'gtol': 1e-12, 'maxcor': 20})
    theta = np.clip(res.x, 0.0, 1.0)
    c = problem.c_min + theta.reshape(shape) * span
    return c, {'initial_objective': J0, 'objective': float(res.fun),
               'iterations': int(res.nit), 'evaluations': len(history),
               'seconds': time.perf_counter() - start, 'message': str(res.message)}


class ScheduleController:
    """simulate() controller that replays a damping schedule, one row per control period."""

    def __init__(self, schedule, period, t0=0.0):
        self.schedule = np.asarray(schedule, float)
        self.period = float(period)
        self.t0 = float(t0)

    def __call__(self, t, x, state):
        b = int(round((t - self.t0) / self.period))
        return self.schedule[min(b, len(self.schedule) - 1)]


def resimulate(model, t, u, ud, schedule, control_every, since, output_every=10):
    """The core's own run of a schedule: (closed_loop.Figures, SimulationResult)."""
    period = control_every * float(t[1] - t[0])
    result = simulate(model, t, u, ud, controller=ScheduleController(schedule, period, t[0]),
                      control_every=control_every, output_every=output_every)
    return cl.figures(result, since), result


def schedule_of_run(result, n_blocks, control_every, every_out):
    """The damping schedule (n_blocks, n_s) a closed-loop run applied, from its record.

    ``result`` must have been kept every ``every_out`` internal steps with ``control_every``
    a multiple of ``every_out`` (each control period then starts on a kept sample).
    """
    if control_every % every_out:
        raise InputError(SOURCE, 'output_every', every_out,
                         f'must divide control_every ({control_every})')
    return np.asarray(result.damping[::control_every // every_out][:n_blocks], float)


def coarsen(schedule, factor):
    """Average a schedule over groups of ``factor`` control periods."""
    schedule = np.asarray(schedule, float)
    n = -(-len(schedule) // factor)
    pad = np.concatenate([schedule, np.repeat(schedule[-1:], n * factor - len(schedule), 0)])
    return pad.reshape(n, factor, -1).mean(axis=1)


def semi_active_bound(problem, starts, maxiter=200, screen_maxiter=None, hits_allowed=0,
                      max_weight_raises=3, progress=None):
    """Best schedule over several starts, verified by the core's own run.

    ``starts``: name -> schedule (n_blocks, n_s). Each start is optimised for
    ``screen_maxiter`` L-BFGS-B iterations (default ``maxiter``); the best (by the penalised
    objective) is then optimised for ``maxiter`` more. It is re-run with :func:`resimulate`; if
    that run hits the stops more than ``hits_allowed`` times, the stroke weight is raised
    tenfold and the schedule re-optimised.
    """
    if not starts:
        raise InputError(SOURCE, 'starts', starts, 'must name at least one schedule')
    screen = int(maxiter if screen_maxiter is None else screen_maxiter)
    say = progress or (lambda text: None)
    outcomes = {}
    best = None

    def record(name, c, info):
        ms, pen = problem.cost_terms(problem.forward(c))
        info.update(initial_rms=float(np.sqrt(problem.reference_ms * info['initial_objective'])),
                    final_rms=float(np.sqrt(ms)), penalty=pen / problem.reference_ms)
        outcomes[name] = info
        say(f'  {name}: objective {info["initial_objective"]:.4f} -> '
            f'{info["objective"]:.4f} (full-rate RMS a_z {info["final_rms"]:.4f} m/s^2), '
            f'{info["iterations"]} iterations, {info["seconds"]:.1f} s')

    for name, initial in starts.items():
        c, info = optimise_schedule(problem, initial, maxiter=screen)
        record(f'start {name}', c, info)
        if best is None or info['objective'] < best[2]:
            best = (name, c, info['objective'])
    name, c, _ = best
    if screen < maxiter:
        c, info = optimise_schedule(problem, c, maxiter=maxiter)
        record(f'polish of {name}', c, info)
    period = problem.control_every * problem.dt
    for attempt in range(max_weight_raises + 1):
        fig, result = resimulate(problem.model, problem.t, problem.u, problem.ud, c,
                                 problem.control_every, problem.since, output_every=1)
        if fig.end_stop_hits <= hits_allowed or attempt == max_weight_raises:
            break
        problem.stroke_weight *= 10.0
        say(f'  core run hits the stops {fig.end_stop_hits} times: stroke weight '
            f'{problem.stroke_weight:g}, re-optimising')
        c, _ = optimise_schedule(problem, c, maxiter=maxiter)
    traj = problem.forward(c)
    cabin = problem.model.spec.body(problem.model.spec.cabin)
    _, a_core = result.point_motion(cabin.name, cabin.cg)
    scale = float(np.sqrt(np.mean(a_core ** 2)))
    mismatch = float(np.max(np.abs(a_core - traj.accel))) / max(scale, 1e-300)
    fig10 = cl.figures(simulate(problem.model, problem.t, problem.u, problem.ud,
                                controller=ScheduleController(c, period, problem.t[0]),
                                control_every=problem.control_every, output_every=10),
                       problem.since)
    return BoundResult(schedule=c, accel_rms=float(np.sqrt(problem.cost_terms(traj)[0])),
                       figures=fig10,
                       core_accel_rms_full=float(np.sqrt(np.mean(a_core[problem.window] ** 2))),
                       forward_mismatch=mismatch, start=name, starts=outcomes, period=period,
                       stroke_weight=problem.stroke_weight)
