"""Time integration of a :class:`~sealab_ros.core.model.VesselModel`.

Two fixed-step schemes on the same model, both fed the inputs as a record sampled at the
internal step ``dt`` and taken as piecewise linear between samples:

- ``'exact'``: the linear time-invariant part is integrated exactly by the matrix exponential
  with a first-order hold on the generalised forces (the discretisation of ``scipy.signal.lsim``
  with ``interp=True``). When no nonlinear element activates, a whole record is solved at once in
  modal coordinates with ``scipy.signal.lfilter`` (one first-order recursion per mode, in C).
  Otherwise the nonlinear forces (lift-off, end stops, semi-active damping, speed changes) are
  added per step with a second-order exponential predictor-corrector (ETD2RK, Cox & Matthews
  2002): predict with the force held, correct with the force interpolated linearly.
- ``'rk4'``: classical fourth-order Runge-Kutta on the full equations, inputs interpolated
  linearly at the half step. Used as an independent check of the exact scheme.
"""
import dataclasses

import numpy as np
import scipy.linalg
import scipy.signal

from sealab_ros.core.errors import InputError

METHODS = ('exact', 'rk4')
# Modal decoupling is only trusted when the eigenvector matrix is well conditioned.
MODAL_CONDITION_LIMIT = 1e8
# Samples per block of the modal pass: the block's arrays stay in cache.
MODAL_BLOCK = 8192


@dataclasses.dataclass
class ElementState:
    """Element quantities at one instant (arrays over suspensions / contacts)."""

    stroke: np.ndarray
    stroke_rate: np.ndarray
    suspension_force: np.ndarray     # dynamic force on the upper end (N, + pushes it up)
    end_stop_active: np.ndarray
    contact_force: np.ndarray        # total force of the water on the body (N, >= 0 if lift-off)
    contact_wet: np.ndarray


class NonlinearForces:
    """Generalised forces of everything the LTI matrices leave out, vectorised over elements."""

    def __init__(self, model):
        self.model = model
        m = model
        self.c_nominal = m.sus_c.copy()
        self.has_stops = bool(np.any(np.isfinite(m.sus_lower_limit))
                              or np.any(np.isfinite(m.sus_upper_limit)))
        self.has_lift_off = bool(np.any(m.con_lift_off))
        # Contact terms already in the LTI matrices: only those wet at equilibrium.
        self.k_ref = (m.con_k0 + m.con_k_u2 * m.reference_speed ** 2) * m.con_active
        self.c_ref = (m.con_c0 + m.con_c_u * m.reference_speed) * m.con_active
        C_ref, K_ref = m.speed_matrices(m.reference_speed, include_contacts=False)
        self._C_speed_ref = C_ref
        self._K_speed_ref = K_ref
        # Contiguous transposes: numpy's matmul by an F-order (transposed) matrix is several
        # times slower on the long sample axes of _collect and the batch engine.
        self._sus_GT, self._sus_HT, self._con_GT, self._con_HT = (
            np.ascontiguousarray(x.T) for x in (m.sus_G, m.sus_H, m.con_G, m.con_H))
        self._speed_dependent = bool(np.any(m.con_k_u2) or np.any(m.con_c_u)
                                     or len(m.foil_names) or any(
                                         np.any(p['damping_per_speed'])
                                         or np.any(p['restoring_per_speed'])
                                         or np.any(p['restoring_per_speed_squared'])
                                         for _, p in m.hydro))

    def active(self, damping, speed):
        """Whether this step needs the nonlinear path at all."""
        if self.has_stops or self.has_lift_off:
            return True
        if damping is not None and not np.array_equal(damping, self.c_nominal):
            return True
        return speed is not None and self._speed_dependent and speed != \
            self.model.reference_speed

    def __call__(self, q, v, u, ud, damping=None, speed=None, want_state=False,
                 held_dry=None):
        """Generalised force Q_nl; q, v, u, ud may carry a leading sample axis.

        ``held_dry`` (n_contacts,) bool: lift-off contacts taken as dry whatever their
        immersion (a state filter's gate for contacts its Gaussian puts out of the water)."""
        m = self.model
        s = q @ self._sus_GT + u @ self._sus_HT
        sd = v @ self._sus_GT + ud @ self._sus_HT
        c = self.c_nominal if damping is None else damping
        f_sus = -(c - self.c_nominal) * sd
        stop_active = np.zeros(s.shape, bool)
        if self.has_stops:
            over = s - m.sus_upper_limit
            under = s - m.sus_lower_limit
            high = over > 0.0
            low = under < 0.0
            with np.errstate(invalid='ignore'):
                push_down = np.minimum(0.0, -m.sus_stop_k * over - m.sus_stop_c * sd)
                push_up = np.maximum(0.0, -m.sus_stop_k * under - m.sus_stop_c * sd)
            f_stop = np.where(high, push_down, 0.0) + np.where(low, push_up, 0.0)
            stop_active = high | low
            f_sus = f_sus + f_stop
        Q = f_sus @ m.sus_G
        speed_now = m.reference_speed if speed is None else np.asarray(speed, float)
        if np.ndim(speed_now) and np.ndim(q) > 1:
            speed_now = speed_now[:, None]
        contact_total = np.zeros(np.shape(q)[:-1] + (0,))
        wet = np.zeros(np.shape(q)[:-1] + (0,), bool)
        if len(m.contact_names):
            sc = q @ self._con_GT + u @ self._con_HT
            scd = v @ self._con_GT + ud @ self._con_HT
            k = m.con_k0 + m.con_k_u2 * speed_now ** 2
            cc = m.con_c0 + m.con_c_u * speed_now
            immersion = m.con_immersion - sc
            total = k * immersion - cc * scd
            linear = m.con_preload - self.k_ref * sc - self.c_ref * scd
            wet = immersion > 0.0
            if held_dry is not None:
                wet = wet & ~(held_dry & m.con_lift_off)
            contact_total = np.where(m.con_lift_off,
                                     np.where(wet, np.maximum(total, 0.0), 0.0), total)
            Q = Q + (contact_total - linear) @ m.con_G
        if speed is not None and self._speed_dependent:
            speeds = np.atleast_1d(np.asarray(speed, float))
            if np.any(speeds != m.reference_speed):
                Q = Q + self._speed_forces(q, v, speed)
        if not want_state:
            return Q
        f_dynamic = -(m.sus_k * s + self.c_nominal * sd) + f_sus
        return Q, ElementState(stroke=s, stroke_rate=sd, suspension_force=f_dynamic,
                               end_stop_active=stop_active, contact_force=contact_total,
                               contact_wet=wet)

    def _speed_forces(self, q, v, speed):
        m = self.model
        if np.ndim(speed) == 0:
            C_now, K_now = m.speed_matrices(float(speed), include_contacts=False)
            Q = -(v @ (C_now - self._C_speed_ref).T + q @ (K_now - self._K_speed_ref).T)
            if len(m.foil_names):
                d_lift = m.foil_qs * (speed ** 2 - m.reference_speed ** 2) * m.foil_cl0
                Q = Q + np.where(m.foil_constant_lift, 0.0, d_lift) @ m.foil_G
            return Q
        return np.array([self._speed_forces(q[i], v[i], float(speed[i]))
                         for i in range(len(speed))])


def foh_discretisation(A, B, dt):
    """(Ad, Bd0, Bd1) with x[k+1] = Ad x[k] + Bd0 Q[k] + Bd1 Q[k+1] for Q linear over the step."""
    n, m = B.shape
    block = np.zeros((n + 2 * m, n + 2 * m))
    block[:n, :n] = A * dt
    block[:n, n:n + m] = B * dt
    block[n:n + m, n + m:] = np.eye(m)
    expm = scipy.linalg.expm(block)
    Ad = expm[:n, :n]
    Bd1 = expm[:n, n + m:]
    Bd0 = expm[:n, n:n + m] - Bd1
    return Ad, Bd0, Bd1


#: Largest omega dt of an element the exact scheme takes explicitly (an end stop, a contact
#: that lifts off) before a step is too long for it. 1-DOF, 80 kg on a 2 MN/m elastic stop,
#: nothing damped (omega 158 rad/s), 2 s: energy kept 0.96 at omega dt 0.16, 0.67 at 0.32,
#: 0.17 at 0.79; a single impact's restitution within 0.2 % up to 0.32.
STIFF_OMEGA_DT_MAX = 0.35
#: Largest rate dt of the commanded damping beyond nominal, (c_max - c) / m_eff, which the
#: scheme also takes explicitly: sealab_three_wing held at c_max (206 1/s on its skids'
#: m_eff) is stable at 10 ms (rate dt 2.1) and diverges at 20 ms; accuracy goes well before.
DAMPING_RATE_DT_MAX = 1.0


def step_size_warnings(model, dt):
    """Why ``dt`` (s) is too long for the elements the exact scheme takes explicitly: a list
    of messages (empty if none), each naming the element, its omega dt (end stops, contacts
    that lift off: sqrt(k / m_eff)) or rate dt (the damping commanded beyond nominal up to
    c_max, and a lifting contact's damping: c / m_eff), the limit, and the longest step that
    keeps within it. ``m_eff = 1 / (g M^-1 g^T)`` is the mass the element's row ``g`` sees."""
    m = model
    checks = []
    for i, name in enumerate(m.suspension_names):
        g = m.sus_G[i]
        inv_mass = float(g @ m.M_inv @ g)
        if m.sus_stop_k[i] > 0.0:
            checks.append((f'{name} end stop ({m.sus_stop_k[i]:g} N/m)', 'omega',
                           np.sqrt(m.sus_stop_k[i] * inv_mass), STIFF_OMEGA_DT_MAX))
        extra = m.sus_c_max[i] - m.sus_c[i]
        if extra > 0.0:
            checks.append((f'{name} damping up to c_max ({m.sus_c_max[i]:g} N s/m)', 'rate',
                           extra * inv_mass, DAMPING_RATE_DT_MAX))
    speed = m.reference_speed
    for j, name in enumerate(m.contact_names):
        if not m.con_lift_off[j]:
            continue
        g = m.con_G[j]
        inv_mass = float(g @ m.M_inv @ g)
        k = m.con_k0[j] + m.con_k_u2[j] * speed ** 2
        c = m.con_c0[j] + m.con_c_u[j] * speed
        if k > 0.0:
            checks.append((f'contact {name} ({k:g} N/m, lifting off)', 'omega',
                           np.sqrt(k * inv_mass), STIFF_OMEGA_DT_MAX))
        if c > 0.0:
            checks.append((f'contact {name} damping ({c:g} N s/m, lifting off)', 'rate',
                           c * inv_mass, DAMPING_RATE_DT_MAX))
    unit = {'omega': 'rad/s', 'rate': '1/s'}
    return [f'internal_dt {dt:g} s is long for {what}: {kind} dt {value * dt:.2f} > {limit:g} '
            f'({kind} {value:.4g} {unit[kind]}); {limit / value:.3g} s or shorter keeps within '
            f'it' for what, kind, value, limit in checks if value * dt > limit]


class Integrator:
    """Fixed-step integrator of one model; state ``x = [q, q']`` about static equilibrium."""

    def __init__(self, model, dt, method='exact'):
        if method not in METHODS:
            raise InputError(model.source, 'method', method, f'must be one of {METHODS}')
        if not (np.isfinite(dt) and 0.0 < dt <= 0.1):
            raise InputError(model.source, 'dt', dt, 'must be a number in (0, 0.1] (s)')
        self.model = model
        self.dt = float(dt)
        self.method = method
        self.A, self.B = model.state_matrices()
        self.Ad, self.Bd0, self.Bd1 = foh_discretisation(self.A, self.B, self.dt)
        self.Bsum = self.Bd0 + self.Bd1
        self.nonlinear = NonlinearForces(model)
        self._modal = None

    # --------------------------------------------------------------- generalised inputs
    def linear_forces(self, u, ud):
        """E_u u + E_v u' for records of shape (N, n_inputs) -> (N, n)."""
        m = self.model
        return u @ np.ascontiguousarray(m.E_u.T) + ud @ np.ascontiguousarray(m.E_v.T)

    # --------------------------------------------------------------- modal fast path
    def _modal_form(self):
        if self._modal is None:
            lam, V = np.linalg.eig(self.Ad)
            cond = np.linalg.cond(V)
            if not np.isfinite(cond) or cond > MODAL_CONDITION_LIMIT:
                self._modal = False
            else:
                V_inv = np.linalg.inv(V)
                # Contiguous real and imaginary parts: numpy's matmul takes BLAS only then.
                self._modal = (lam, V, V_inv, np.ascontiguousarray(V.real),
                               np.ascontiguousarray(V.imag), np.ascontiguousarray(V_inv.real),
                               np.ascontiguousarray(V_inv.imag))
        return self._modal

    def solve_linear(self, x0, Q):
        """States at every sample for generalised forces ``Q`` (N+1, n): pure LTI, no elements.

        Returns (N+1, 2n). Uses the modal recursion when the eigenvectors are well
        conditioned, a plain loop otherwise. ``Q`` may carry a leading batch axis (R, N+1, n)
        with ``x0`` (R, 2n): realisations are integrated together.
        """
        Q = np.asarray(Q, float)
        x0 = np.asarray(x0, float)
        modal = self._modal_form()
        if modal is not False and Q.ndim == 2:
            return self._solve_modal_blocks(x0, Q, modal)
        if modal is not False:
            lam, V, V_inv, V_re, V_im, Vi_re, Vi_im = modal
            # Work transposed (dofs x samples, contiguous): BLAS on contiguous operands, real
            # products only (a mixed real-complex matmul skips BLAS), and each mode's lfilter
            # reads one contiguous row.
            QT = np.ascontiguousarray(np.swapaxes(Q, -1, -2))              # (..., n, N+1)
            driveT = (self.Bd0 @ QT)[..., :-1] + (self.Bd1 @ QT)[..., 1:]   # (..., 2n, N)
            e = np.empty(driveT.shape, complex)
            e.real = Vi_re @ driveT
            e.imag = Vi_im @ driveT
            z0 = x0 @ V_inv.T
            z = np.empty(e.shape[:-1] + (e.shape[-1] + 1,), complex)       # (..., 2n, N+1)
            z[..., 0] = z0
            for j, lam_j in enumerate(lam):
                zi = (lam_j * z0[..., j])[..., None]
                z[..., j, 1:] = scipy.signal.lfilter([1.0], [1.0, -lam_j], e[..., j, :],
                                                     axis=-1, zi=zi)[0]
            x = V_re @ np.ascontiguousarray(z.real) - V_im @ np.ascontiguousarray(z.imag)
            return np.ascontiguousarray(np.swapaxes(x, -1, -2))
        drive = Q[..., :-1, :] @ self.Bd0.T + Q[..., 1:, :] @ self.Bd1.T   # (..., N, 2n)
        x = np.empty(drive.shape[:-2] + (drive.shape[-2] + 1, drive.shape[-1]))
        x[..., 0, :] = x0
        AdT = self.Ad.T
        for k in range(drive.shape[-2]):
            x[..., k + 1, :] = x[..., k, :] @ AdT + drive[..., k, :]
        return x

    def _solve_modal_blocks(self, x0, Q, modal, block=MODAL_BLOCK):
        """Modal recursion over cache-sized blocks; each mode's state carries across blocks."""
        lam, V, V_inv, V_re, V_im, Vi_re, Vi_im = modal
        steps = Q.shape[0] - 1
        out = np.empty((steps + 1, 2 * self.model.n))
        out[0] = x0
        z = V_inv @ x0
        for start in range(0, steps, block):
            stop = min(start + block, steps)
            QT = np.ascontiguousarray(Q[start:stop + 1].T)
            driveT = (self.Bd0 @ QT)[:, :-1] + (self.Bd1 @ QT)[:, 1:]
            e = (Vi_re @ driveT) + 1j * (Vi_im @ driveT)
            zb = np.empty_like(e)
            for j, lam_j in enumerate(lam):
                zb[j] = scipy.signal.lfilter([1.0], [1.0, -lam_j], e[j],
                                             zi=[lam_j * z[j]])[0]
            z = zb[:, -1]
            out[start + 1:stop + 1] = (V_re @ zb.real - V_im @ zb.imag).T
        return out

    # --------------------------------------------------------------- general stepping
    def step_block(self, x0, u, ud, damping=None, speed=None):
        """Integrate len(u) - 1 steps from x0 with inputs u, ud of shape (m+1, n_inputs).

        ``damping`` (n_suspensions,) is held over the block; ``speed`` is None (reference speed)
        or an array (m+1,) of forward speeds. Returns states (m+1, 2n) including x0.
        """
        u = np.asarray(u, float)
        ud = np.asarray(ud, float)
        steps = u.shape[0] - 1
        n = self.model.n
        Qlin = self.linear_forces(u, ud)
        x = np.empty((steps + 1, 2 * n))
        x[0] = x0
        nl = self.nonlinear
        const_speed = None if speed is None else np.asarray(speed, float)
        if self.method == 'exact':
            drive = Qlin[:-1] @ self.Bd0.T + Qlin[1:] @ self.Bd1.T
            if not nl.active(damping, None if const_speed is None else
                             (const_speed[0] if np.all(const_speed == const_speed[0])
                              else np.nan)):
                x[1:] = self._lti_steps(x0, drive)
                return x
            if const_speed is None:
                x[1:] = self._etd2_fixed_speed(x0, u, ud, drive, damping)
                return x
            AdT, BsumT, Bd1T = self.Ad.T, self.Bsum.T, self.Bd1.T
            xk = np.array(x0, float)
            sp = const_speed
            N_k = nl(xk[:n], xk[n:], u[0], ud[0], damping, sp[0])
            for k in range(steps):
                pred = xk @ AdT + drive[k] + N_k @ BsumT
                N_pred = nl(pred[:n], pred[n:], u[k + 1], ud[k + 1], damping, sp[k + 1])
                xk = pred + (N_pred - N_k) @ Bd1T
                # The force at the new state (not the predicted one) starts the next step.
                N_k = nl(xk[:n], xk[n:], u[k + 1], ud[k + 1], damping, sp[k + 1])
                x[k + 1] = xk
            return x
        return self._rk4_block(x0, u, ud, Qlin, damping, const_speed)

    def _element_tables(self):
        """Stacked element rows so one product gives every stroke, rate and immersion."""
        if getattr(self, '_tables', None) is None:
            m = self.model
            n, n_s, n_c = m.n, m.n_suspensions, len(m.contact_names)
            rows_x = np.zeros((2 * n_s + 2 * n_c, 2 * n))
            rows_x[:n_s, :n] = m.sus_G
            rows_x[n_s:2 * n_s, n:] = m.sus_G
            rows_x[2 * n_s:2 * n_s + n_c, :n] = m.con_G
            rows_x[2 * n_s + n_c:, n:] = m.con_G
            rows_u = np.zeros((2 * n_s + 2 * n_c, 2 * m.n_inputs))
            rows_u[:n_s, :m.n_inputs] = m.sus_H
            rows_u[n_s:2 * n_s, m.n_inputs:] = m.sus_H
            rows_u[2 * n_s:2 * n_s + n_c, :m.n_inputs] = m.con_H
            rows_u[2 * n_s + n_c:, m.n_inputs:] = m.con_H
            force_rows = np.vstack([m.sus_G, m.con_G])            # (n_s + n_c, n)
            B_force = self.B @ force_rows.T                        # (2n, n_s + n_c)
            self._tables = dict(
                rows_xT=rows_x.T.copy(), rows_uT=rows_u.T.copy(),
                BsumFT=(self.Bsum @ force_rows.T).T.copy(),
                Bd1FT=(self.Bd1 @ force_rows.T).T.copy(), BFT=B_force.T.copy())
        return self._tables

    def _element_forces(self, e, dc, has_stops, lift, m, nl):
        """Element forces (n_s + n_c,) from stacked strokes/rates ``e``, beyond the LTI part."""
        n_s = m.n_suspensions
        n_c = len(m.contact_names)
        s = e[:n_s]
        sd = e[n_s:2 * n_s]
        f_s = -dc * sd
        if has_stops:
            over = s - m.sus_upper_limit
            under = s - m.sus_lower_limit
            if over.max(initial=-1.0) > 0.0 or under.min(initial=1.0) < 0.0:
                # A suspension without limits has k_stop 0 and limits at +-inf: 0 * inf is a
                # NaN that np.where discards.
                with np.errstate(invalid='ignore'):
                    f_s = f_s + np.where(over > 0.0, np.minimum(
                        0.0, -m.sus_stop_k * over - m.sus_stop_c * sd), 0.0) + np.where(
                        under < 0.0, np.maximum(0.0, -m.sus_stop_k * under - m.sus_stop_c * sd),
                        0.0)
        if n_c:
            sc = e[2 * n_s:2 * n_s + n_c]
            scd = e[2 * n_s + n_c:]
            immersion = m.con_immersion - sc
            total = nl.k_now * immersion - nl.c_now * scd
            actual = np.where(lift & (immersion <= 0.0), 0.0,
                              np.where(lift, np.maximum(total, 0.0), total))
            f_c = actual - (m.con_preload - nl.k_ref * sc - nl.c_ref * scd)
            return np.concatenate([f_s, f_c])
        return f_s

    def _etd2_fixed_speed(self, x0, u, ud, drive, damping):
        """ETD2RK steps at the reference speed: the hot loop of the plant, kept lean."""
        m = self.model
        nl = self.nonlinear
        nl.k_now = m.con_k0 + m.con_k_u2 * m.reference_speed ** 2
        nl.c_now = m.con_c0 + m.con_c_u * m.reference_speed
        tab = self._element_tables()
        rows_xT, rows_uT = tab['rows_xT'], tab['rows_uT']
        BsumFT, Bd1FT = tab['BsumFT'], tab['Bd1FT']
        AdT = self.Ad.T
        uu = np.hstack([u, ud]) @ rows_uT                  # input part of every element row
        dc = (nl.c_nominal if damping is None else damping) - nl.c_nominal
        has_stops = nl.has_stops
        lift = m.con_lift_off
        force = self._element_forces
        steps = u.shape[0] - 1
        out = np.empty((steps, 2 * m.n))
        xk = np.array(x0, float)
        f_k = force(xk @ rows_xT + uu[0], dc, has_stops, lift, m, nl)
        for k in range(steps):
            pred = xk @ AdT + drive[k] + f_k @ BsumFT
            f_pred = force(pred @ rows_xT + uu[k + 1], dc, has_stops, lift, m, nl)
            xk = pred + (f_pred - f_k) @ Bd1FT
            f_k = force(xk @ rows_xT + uu[k + 1], dc, has_stops, lift, m, nl)
            out[k] = xk
        return out

    def _lti_steps(self, x0, drive):
        out = np.empty_like(drive)
        AdT = self.Ad.T
        xk = np.array(x0, float)
        for k in range(drive.shape[0]):
            xk = xk @ AdT + drive[k]
            out[k] = xk
        return out

    def _rk4_block(self, x0, u, ud, Qlin, damping, speed):
        m = self.model
        n = m.n
        A, B = self.A, self.B
        nl = self.nonlinear
        h = self.dt
        steps = u.shape[0] - 1
        x = np.empty((steps + 1, 2 * n))
        x[0] = x0
        use_nl = nl.active(damping, None if speed is None else np.nan)

        def f(xs, Qs, us, uds, sp):
            Qt = Qs + (nl(xs[:n], xs[n:], us, uds, damping, sp) if use_nl else 0.0)
            return A @ xs + B @ Qt

        xk = np.array(x0, float)
        for k in range(steps):
            Qm = 0.5 * (Qlin[k] + Qlin[k + 1])
            um = 0.5 * (u[k] + u[k + 1])
            udm = 0.5 * (ud[k] + ud[k + 1])
            s0 = s1 = sm = None
            if speed is not None:
                s0, s1 = speed[k], speed[k + 1]
                sm = 0.5 * (s0 + s1)
            k1 = f(xk, Qlin[k], u[k], ud[k], s0)
            k2 = f(xk + 0.5 * h * k1, Qm, um, udm, sm)
            k3 = f(xk + 0.5 * h * k2, Qm, um, udm, sm)
            k4 = f(xk + h * k3, Qlin[k + 1], u[k + 1], ud[k + 1], s1)
            xk = xk + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            x[k + 1] = xk
        return x

    # --------------------------------------------------------------- derived outputs
    def accelerations(self, x, u, ud, damping=None, speed=None):
        """q'' at each sample of a state record (N, 2n), from the equations of motion."""
        m = self.model
        n = m.n
        q, v = x[:, :n], x[:, n:]
        Q = self.linear_forces(u, ud)
        if self.nonlinear.active(damping, None if speed is None else np.nan):
            Q = Q + self.nonlinear(q, v, u, ud, damping, speed)
        return (Q - q @ m.K.T - v @ m.C.T) @ m.M_inv.T
