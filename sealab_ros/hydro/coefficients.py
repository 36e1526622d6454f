"""Cached hydrodynamic coefficients: file format, interpolation and the radiation memory fit.

numpy and scipy only, so the shipped caches work without the BEM solver installed.

A cache (``VESSEL.hydro.npz`` next to the vessel file, written by :mod:`sealab_ros.hydro.bem`)
holds, for one hull over the frequencies ``omega`` (rad/s) and its dofs (heave, roll, pitch
about the body's cg):

- ``added_mass`` A(omega) and ``radiation_damping`` B(omega), (F, d, d);
- ``added_mass_infinite`` A(inf) and ``added_mass_zero`` A(0), (d, d), solved at those limits;
- ``excitation`` X(omega, beta), (F, H, d) complex: force per unit wave amplitude for waves
  travelling towards ``wave_direction`` beta (rad, 0 = towards +x, Capytaine's convention);
- ``hydrostatic_stiffness`` (d, d), ``rho``, ``g`` and a JSON ``metadata`` string (geometry, mesh,
  solver version).

Radiation memory (Cummins 1962, "The impulse response function and ship motions", Schiffstechnik
9): the time-domain equation is

    (M + A_inf) q'' + integral_0^t k(t - tau) q'(tau) dtau + C q' + K q = F(t),

with the retardation function's transform K(j omega) = B(omega) + j omega (A(omega) - A_inf)
(Ogilvie 1964). :func:`fit_radiation` identifies K(s) ~ P(s) / Q(s) in the frequency domain
(Perez & Fossen 2009, "A Matlab toolbox for parametric identification of radiation-force models
of ships and offshore structures", Modeling, Identification and Control 30(1) 1-15): P has a zero
at s = 0 (K(0) = 0) and degree n - 1, Q is monic of degree n (relative degree 1, so k(0+) is
finite), fitted by linearised least squares (Levy 1959) refined by Sanathanan-Koerner iterations
(1963, weights 1 / |Q_previous(j omega)|^2) and a Gauss-Newton (Levenberg-Marquardt) refinement
of the output error |P/Q - K|; unstable roots of Q are reflected into the left half-plane and P
is refitted for the stable Q. The state-space form x_r' = A_r x_r + B_r q',
mu = C_r x_r replaces the convolution.
"""
import dataclasses
import json
import math
import os

import numpy as np
import scipy.interpolate
import scipy.optimize
import scipy.signal

from sealab_ros.core.errors import InputError

FORMAT = 'sealab_ros.hydro/1'
DOF_NAMES = ('heave', 'roll', 'pitch')
_ARRAYS = ('omega', 'added_mass', 'radiation_damping', 'added_mass_infinite', 'added_mass_zero',
           'wave_direction', 'excitation', 'hydrostatic_stiffness')


@dataclasses.dataclass(frozen=True)
class HydroCoefficients:
    """Frequency-domain coefficients of one hull (SI units, about the body's cg)."""

    omega: np.ndarray                  # (F,) rad/s, increasing, > 0
    dofs: tuple                        # d names from DOF_NAMES
    added_mass: np.ndarray             # (F, d, d) kg, kg m, kg m^2
    radiation_damping: np.ndarray      # (F, d, d)
    added_mass_infinite: np.ndarray    # (d, d)
    added_mass_zero: np.ndarray        # (d, d)
    wave_direction: np.ndarray         # (H,) rad
    excitation: np.ndarray             # (F, H, d) complex, per metre of wave amplitude
    hydrostatic_stiffness: np.ndarray  # (d, d)
    rho: float
    g: float
    metadata: dict
    path: str = ''

    def index(self, dofs, source=None, field='dofs'):
        """Positions of ``dofs`` in this cache, refusing dofs it does not hold."""
        missing = [d for d in dofs if d not in self.dofs]
        if missing:
            raise InputError(source or self.path, field, list(dofs),
                             f'the coefficient file holds only {", ".join(self.dofs)}')
        return [self.dofs.index(d) for d in dofs]

    def at_frequency(self, omega, dofs=None, source=None, field='frequency'):
        """(A(omega), B(omega)) over ``dofs``, linear interpolation between the solved samples."""
        w = float(omega)
        lo, hi = float(self.omega[0]), float(self.omega[-1])
        if not (math.isfinite(w) and lo <= w <= hi):
            raise InputError(source or self.path, field, omega,
                             f'must lie within the solved range {lo:g}..{hi:g} rad/s')
        idx = self.index(dofs or self.dofs, source)
        sel = np.ix_(idx, idx)
        added = scipy.interpolate.make_interp_spline(self.omega, self.added_mass, k=1)(w)
        damping = scipy.interpolate.make_interp_spline(self.omega, self.radiation_damping,
                                                       k=1)(w)
        return added[sel], damping[sel]

    def retardation_transfer(self, dofs=None):
        """K(j omega) = B(omega) + j omega (A(omega) - A_inf) at the solved omegas, (F, d, d)."""
        idx = self.index(dofs or self.dofs)
        sel = (slice(None),) + np.ix_(idx, idx)
        return (self.radiation_damping[sel] + 1j * self.omega[:, None, None]
                * (self.added_mass[sel] - self.added_mass_infinite[np.ix_(idx, idx)]))

    def excitation_at(self, omega, direction=0.0, dofs=None):
        """Complex excitation force per metre of wave amplitude at one frequency and heading."""
        idx = self.index(dofs or self.dofs)
        h = int(np.argmin(np.abs(np.angle(np.exp(1j * (self.wave_direction - direction))))))
        if abs(np.angle(np.exp(1j * (self.wave_direction[h] - direction)))) > 1e-6:
            raise InputError(self.path, 'wave_direction', direction,
                             f'solved only for {np.round(self.wave_direction, 4).tolist()} rad')
        column = self.excitation[:, h, :][:, idx]
        return np.array([np.interp(omega, self.omega, column[:, j].real)
                         + 1j * np.interp(omega, self.omega, column[:, j].imag)
                         for j in range(len(idx))])


def write_coefficients(path, coefficients):
    """Write a cache file (npz; every array plain numeric, metadata as a JSON string)."""
    c = coefficients
    arrays = {name: np.asarray(getattr(c, name)) for name in _ARRAYS}
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    with open(path, 'wb') as handle:
        np.savez_compressed(handle, format=np.array(FORMAT), dofs=np.array(c.dofs),
                            rho=np.array(c.rho), g=np.array(c.g),
                            metadata=np.array(json.dumps(c.metadata, sort_keys=True)),
                            **arrays)
    return path


def read_coefficients(path, source=None):
    """Read and check a cache file; every refusal is an InputError naming the file and field."""
    where = source or path
    if not os.path.isfile(path):
        raise InputError(where, 'coefficients', path,
                         'no such coefficient file: compute it with '
                         '`python -m sealab_ros.hydro VESSEL` (needs pip install .[hydro])')
    try:
        with np.load(path, allow_pickle=False) as data:
            raw = {key: data[key] for key in data.files}
    except (OSError, ValueError) as error:
        raise InputError(where, 'coefficients', path, f'must be a .npz cache: {error}') from None
    missing = [k for k in ('format', 'dofs', 'rho', 'g', 'metadata', *_ARRAYS) if k not in raw]
    if missing:
        raise InputError(path, 'arrays', missing, 'missing from the cache file')
    if str(raw['format']) != FORMAT:
        raise InputError(path, 'format', str(raw['format']), f'must be {FORMAT}')
    dofs = tuple(str(d) for d in raw['dofs'])
    if not dofs or any(d not in DOF_NAMES for d in dofs) or len(set(dofs)) != len(dofs):
        raise InputError(path, 'dofs', list(dofs), f'must be distinct names of {DOF_NAMES}')
    omega = np.asarray(raw['omega'], float)
    d, F = len(dofs), len(omega)
    if F < 4 or not np.all(np.isfinite(omega)) or omega[0] <= 0 or np.any(np.diff(omega) <= 0):
        raise InputError(path, 'omega', omega.tolist()[:5],
                         'must be at least 4 increasing finite frequencies > 0 (rad/s)')
    n_dir = np.asarray(raw['wave_direction']).size
    shapes = {'added_mass': (F, d, d), 'radiation_damping': (F, d, d),
              'added_mass_infinite': (d, d), 'added_mass_zero': (d, d),
              'excitation': (F, n_dir, d), 'hydrostatic_stiffness': (d, d)}
    for key, shape in shapes.items():
        value = np.asarray(raw[key])
        if value.shape != shape or not np.all(np.isfinite(value)):
            raise InputError(path, key, f'shape {value.shape}', f'must be finite, shape {shape}')
    try:
        metadata = json.loads(str(raw['metadata']))
    except ValueError:
        raise InputError(path, 'metadata', str(raw['metadata'])[:40], 'must be JSON') from None
    return HydroCoefficients(
        omega=omega, dofs=dofs, added_mass=np.asarray(raw['added_mass'], float),
        radiation_damping=np.asarray(raw['radiation_damping'], float),
        added_mass_infinite=np.asarray(raw['added_mass_infinite'], float),
        added_mass_zero=np.asarray(raw['added_mass_zero'], float),
        wave_direction=np.asarray(raw['wave_direction'], float).reshape(-1),
        excitation=np.asarray(raw['excitation'], complex),
        hydrostatic_stiffness=np.asarray(raw['hydrostatic_stiffness'], float),
        rho=float(raw['rho']), g=float(raw['g']), metadata=metadata, path=str(path))


# --------------------------------------------------------------------- radiation memory fit
@dataclasses.dataclass(frozen=True)
class RadiationFit:
    """State-space radiation memory over d dofs: x' = A x + B q', mu = C x (force on the body).

    ``errors`` holds, per fitted entry (i, j), the relative rms error of K_ij(j omega) over the
    solved frequencies: ||K_fit - K|| / ||K||; ``orders`` the order chosen for each entry.
    """

    A: np.ndarray
    B: np.ndarray          # (n_x, d)
    C: np.ndarray          # (d, n_x)
    dofs: tuple
    errors: dict
    orders: dict
    source: str = ''       # the cache file fitted

    @property
    def n_states(self):
        return self.A.shape[0]

    @property
    def max_error(self):
        return max(self.errors.values()) if self.errors else 0.0

    def transfer(self, omega):
        """K_fit(j omega), (len(omega), d, d)."""
        omega = np.atleast_1d(np.asarray(omega, float))
        eye = np.eye(self.n_states)
        return np.array([self.C @ np.linalg.solve(1j * w * eye - self.A, self.B) for w in omega])


def _fit_entry(omega, K, order, previous=None, iterations=30):
    """P(s)/Q(s) ~ K(j omega): (numerator, denominator) highest power first, and Q normalised.

    Frequency normalised by ``scale`` (s = scale * s_n) and K by its peak for conditioning.
    ``previous`` is the normalised Q of order - 1: starting points with one more real pole
    (0.5, 2 or 5 times the peak frequency) keep the error from rising with the order.
    """
    scale = float(omega[np.argmax(np.abs(K))])
    peak = float(np.max(np.abs(K)))
    s = 1j * omega / scale
    k = K / peak
    powers_p = np.arange(1, order)            # P(s) = sum p_i s^i, i = 1..n-1 (P(0) = 0)
    powers_q = np.arange(0, order)            # Q(s) = s^n + sum q_i s^i
    basis_p = s[:, None] ** powers_p

    def numerator_for(q):
        """Output-error optimal P for a fixed Q: linear least squares of P/Q on K."""
        basis = basis_p / np.polyval(q, s)[:, None]
        return np.linalg.lstsq(np.vstack([basis.real, basis.imag]),
                               np.concatenate([k.real, k.imag]), rcond=None)[0]

    def residual(theta):
        den = s ** order + (s[:, None] ** powers_q) @ theta[order - 1:]
        r = (basis_p @ theta[:order - 1]) / den - k
        return np.concatenate([r.real, r.imag])

    weight = np.ones_like(omega)
    q = None
    for _ in range(iterations):          # Levy, then Sanathanan-Koerner reweighting
        rows = np.hstack([basis_p, -k[:, None] * s[:, None] ** powers_q])
        rhs = k * s ** order
        W = weight[:, None]
        lhs = np.vstack([(W * rows).real, (W * rows).imag])
        solution = np.linalg.lstsq(lhs, np.concatenate([(weight * rhs).real,
                                                        (weight * rhs).imag]), rcond=None)[0]
        q_new = np.concatenate([[1.0], solution[order - 1:][::-1]])
        converged = q is not None and np.allclose(q_new, q, rtol=1e-10, atol=1e-12)
        q = q_new
        if converged:
            break
        weight = 1.0 / np.maximum(np.abs(np.polyval(q, s)), 1e-12)
    starts = [q]
    if previous is not None:
        starts += [np.polymul(previous, [1.0, a]) for a in (0.5, 2.0, 5.0)]
    best = None
    for q0 in starts:
        # Levenberg-Marquardt on the output error |P/Q - K| (the iterative refinement of
        # Perez & Fossen's identification; the equation error alone stalls for some orders).
        theta = np.concatenate([numerator_for(q0), q0[1:][::-1]])
        fit = scipy.optimize.least_squares(residual, theta, method='lm', max_nfev=200 * order)
        if best is None or fit.cost < best.cost:
            best = fit
    q = np.concatenate([[1.0], best.x[order - 1:][::-1]])
    roots = np.roots(q)
    roots = np.where(roots.real > 0, -roots.real + 1j * roots.imag, roots)   # reflect unstable
    q = np.real(np.poly(roots))
    p = np.concatenate([numerator_for(q)[::-1], [0.0]])   # highest power first, P(0) = 0
    # Undo the normalisations: P(s/scale) / Q(s/scale), Q made monic again.
    p_s = p * peak / scale ** np.arange(order - 1, -1, -1)
    q_s = q / scale ** np.arange(order, -1, -1)
    lead = q_s[0]
    return p_s / lead, q_s / lead, q


def fit_radiation(coefficients, dofs=None, max_order=8, tolerance=0.02, min_order=2,
                  min_damping_ratio=0.05):
    """State-space radiation memory of ``dofs`` (Perez & Fossen 2009 FDI, see module docstring).

    Each entry K_ij with content above 1e-6 of the largest is fitted with the lowest order in
    ``min_order..max_order`` whose relative rms error is below ``tolerance``, else the order
    with the smallest error. Fits with a pole of damping ratio below ``min_damping_ratio`` are
    passed over (unless no order avoids one): the memory of a surface-piercing hull decays
    without resonance, and a nearly undamped pole fits mesh or irregular-frequency ripple and
    rings on in the time domain. The blocks are stacked into one (A, B, C).
    """
    dofs = tuple(dofs or coefficients.dofs)
    K = coefficients.retardation_transfer(dofs)
    omega = coefficients.omega
    d = len(dofs)
    biggest = np.max(np.abs(K)) if K.size else 0.0
    blocks, errors, orders = [], {}, {}
    for i in range(d):
        for j in range(d):
            entry = K[:, i, j]
            norm = np.linalg.norm(entry)
            if biggest == 0.0 or np.max(np.abs(entry)) <= 1e-6 * biggest:
                continue
            best, previous = None, None
            for order in range(min_order, max_order + 1):
                num, den, previous = _fit_entry(omega, entry, order, previous)
                fitted = np.polyval(num, 1j * omega) / np.polyval(den, 1j * omega)
                error = float(np.linalg.norm(fitted - entry) / norm)
                poles = np.roots(den)
                resonant = bool(np.any(-poles.real < min_damping_ratio * np.abs(poles)))
                rank = (resonant, error)
                if best is None or rank < best[0]:
                    best = (rank, order, num, den)
                if error <= tolerance and not resonant:
                    break
            (_, error), order, num, den = best
            a, b, c, dd = scipy.signal.tf2ss(num, den)
            blocks.append((i, j, a, b, c))
            errors[(dofs[i], dofs[j])] = error
            orders[(dofs[i], dofs[j])] = order
    n_x = sum(block[2].shape[0] for block in blocks)
    A = np.zeros((n_x, n_x))
    B = np.zeros((n_x, d))
    C = np.zeros((d, n_x))
    at = 0
    for i, j, a, b, c in blocks:
        m = a.shape[0]
        A[at:at + m, at:at + m] = a
        B[at:at + m, j] = b[:, 0]
        C[i, at:at + m] = c[0]
        at += m
    return RadiationFit(A=A, B=B, C=C, dofs=dofs, errors=errors, orders=orders,
                        source=coefficients.path)
