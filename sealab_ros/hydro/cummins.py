"""Linear time-domain runs and frequency responses of a vessel with Cummins radiation states.

The vessel's ``hydrodynamics`` elements with ``radiation: cummins`` put A(inf) in the mass
matrix and a fitted state-space memory in :meth:`VesselModel.cummins_state_matrices`. This
module integrates that augmented linear system, x = [q, q', x_r], under the model's linear input
forces (water contacts at their static active set, passive damping, reference speed: no lift-off,
end stops or semi-active commands) plus any extra generalised force, with the same first-order-
hold discretisation the core integrators use (exact for forces linear over a step).
"""
import dataclasses

import numpy as np

from sealab_ros.core.errors import InputError
from sealab_ros.core.integrators import foh_discretisation
from sealab_ros.hydro.coefficients import read_coefficients


@dataclasses.dataclass
class CumminsResult:
    t: np.ndarray
    q: np.ndarray          # (N, n)
    v: np.ndarray          # (N, n)
    radiation: np.ndarray  # (N, n_radiation_states)


def simulate_cummins(model, t, u=None, ud=None, force=None, x0=None):
    """Integrate the Cummins form of ``model`` over uniform ``t``.

    ``u``, ``ud`` (N, n_inputs): sea elevations and driven dofs with their rates (None: zero);
    ``force`` (N, n): extra generalised force; ``x0`` (2n + n_r,): initial state (None: rest).
    """
    t = np.asarray(t, float)
    steps = np.diff(t)
    if len(t) < 2 or not np.allclose(steps, steps[0], rtol=1e-6, atol=1e-12) or steps[0] <= 0:
        raise InputError(model.source, 't', len(t), 'must be uniform and hold >= 2 samples')
    n, n_in = model.n, model.n_inputs
    zeros_u = np.zeros((len(t), n_in))
    u = zeros_u if u is None else np.asarray(u, float).reshape(len(t), n_in)
    ud = zeros_u if ud is None else np.asarray(ud, float).reshape(len(t), n_in)
    Q = u @ model.E_u.T + ud @ model.E_v.T
    if force is not None:
        Q = Q + np.asarray(force, float).reshape(len(t), n)
    A, B = model.cummins_state_matrices()
    Ad, Bd0, Bd1 = foh_discretisation(A, B, float(steps[0]))
    x = np.zeros((len(t), A.shape[0]))
    if x0 is not None:
        x[0] = np.asarray(x0, float).reshape(A.shape[0])
    drive = Q[:-1] @ Bd0.T + Q[1:] @ Bd1.T
    AdT = Ad.T
    for k in range(len(t) - 1):
        x[k + 1] = x[k] @ AdT + drive[k]
    return CumminsResult(t=t, q=x[:, :n], v=x[:, n:2 * n], radiation=x[:, 2 * n:])


def dynamic_stiffness(model, omega, radiation='fit'):
    """Z(omega) with Z q = Q for harmonic motion of the Cummins model, (n, n) complex.

    Z = K - omega^2 M + j omega C + j omega sum R^T K_rad(j omega) R, where K_rad is the fitted
    transfer (``radiation='fit'``) or the cached coefficients themselves (``'data'``:
    B(omega) + j omega (A(omega) - A_inf), interpolated), which is the frequency-domain
    reference the fit must reproduce.
    """
    w = float(omega)
    Z = model.K - w ** 2 * model.M + 1j * w * model.C
    for rows, fit in model.radiation:
        if radiation == 'fit':
            transfer = fit.transfer([w])[0]
        elif radiation == 'data':
            cache = read_coefficients(fit.source)
            added, damping = cache.at_frequency(w, fit.dofs)
            idx = cache.index(fit.dofs)
            transfer = damping + 1j * w * (added - cache.added_mass_infinite[np.ix_(idx, idx)])
        else:
            raise InputError(model.source, 'radiation', radiation, 'must be fit or data')
        Z = Z + 1j * w * rows.T @ transfer @ rows
    return Z


def frequency_response(model, omega, radiation='fit'):
    """Complex dof responses (len(omega), n, n_inputs) per unit input amplitude, with memory.

    The Cummins counterpart of :func:`sealab_ros.core.linear_analysis.frequency_response`, which
    uses M, C, K only (for a Cummins model: A(inf) and no radiation damping).
    """
    omega = np.atleast_1d(np.asarray(omega, float))
    out = np.empty((len(omega), model.n, model.n_inputs), complex)
    for j, w in enumerate(omega):
        out[j] = np.linalg.solve(dynamic_stiffness(model, w, radiation),
                                 model.E_u + 1j * w * model.E_v)
    return out
