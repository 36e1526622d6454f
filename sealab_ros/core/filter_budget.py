"""Error budget of the linear state filter: its covariance split exactly by the noise that
built it (a covariance analysis' error budget: Maybeck, *Stochastic Models, Estimation and
Control*, vol. 1, 1979, sec. 6.8; Gelb, *Applied Optimal Estimation*, 1974, sec. 7.2).

The filter's covariance is linear in its sources. With the gains the run actually used
(Joseph's form holds for any gain, the consider update's too), each source's part follows::

    predict:  P_i <- F P_i F' + Q_i             Q_i: van Loan of that noise input alone
    update:   P_i <- (I - K H) P_i (I - K H)' + K R_i K'

and the parts sum to the filter's ``P`` to round-off (:meth:`CovarianceBudget.closure`). The
sources: the start-up covariance by block (sensor-error terms, biases, motion and sea
states, anti-alias states, each with what it implies for the blocks after it), the sea
force and the drift force per dof, the bias walks, the IMU noise carried in the anti-alias
states and any other process noise the transition adds, and each reading kind's R (the
bilinear and censored readings' share apart).

What it tells: which allowance a state's uncertainty comes from, to hold against what the
truth has. For noise the truth has as modelled, a part is also the share of the actual
squared error it causes (the estimate's noise is the filter applied to the noise); a part
for a force the truth lacks is conservatism. Offline and for the linear filter only (the
UKF has no gain of this form); attach before the run and do not reset the filter during it.
No rclpy here.
"""
import numpy as np

from .state_filter import block_van_loan

#: Name of the process noise the per-input split does not hold (the anti-alias states' IMU
#: noise, set per step by StateFilter.transition, and anything added there).
OTHER_PROCESS_NOISE = 'process: IMU noise in the anti-alias states, other'


class CovarianceBudget:
    """Attach to a :class:`~sealab_ros.core.state_filter.StateFilter` before its first step;
    from then on ``parts`` (name -> (dim_x, dim_x)) sum to ``filt.kf.P``.

    ``states`` (state indices, default the displacements and rates) and ``average_from`` (s)
    choose what :meth:`average_shares` averages: each part's diagonal over the steps from
    that time, divided by the average of the total.
    """

    def __init__(self, filt, states=None, average_from=0.0):
        self.filt = filt
        self.states = np.arange(2 * filt.n) if states is None else np.asarray(states, int)
        self.average_from = float(average_from)
        self.parts = {}
        self._diag_sums = {}
        self._total_sum = np.zeros(len(self.states))
        self.steps_averaged = 0
        self._splits = {}
        self._dt = None
        self._kf_predict, self._kf_update = filt.kf.predict, filt.kf.update
        self._transition, self._step = filt.transition, filt.step
        filt.kf.predict, filt.kf.update = self._predict, self._update
        filt.transition, filt.step = self._on_transition, self._on_step

    def detach(self):
        """Give the filter back its own methods."""
        f = self.filt
        f.kf.predict, f.kf.update = self._kf_predict, self._kf_update
        f.transition, f.step = self._transition, self._step

    # -- the sources -------------------------------------------------------------------------

    def _blocks(self):
        """(name, slice) of the state blocks: [motion and sea, anti-alias, biases, terms]."""
        f = self.filt
        blocks = [('motion and sea states', slice(0, f.slice_aa.start))]
        if f.slice_aa_noise.stop > f.slice_aa.start:
            blocks.append(('anti-alias states', slice(f.slice_aa.start, f.slice_aa_noise.stop)))
        blocks += [('biases', slice(f.slice_accel_bias.start, f.slice_gyro_bias.stop)),
                   ('sensor-error terms', slice(f.slice_accel_sensor.start,
                                                f.slice_gyro_sensor.stop))]
        return blocks

    def _start(self):
        """The covariance at attach, split by state block into positive parts: each block's
        uncertainty with what it implies for the blocks after it (``P[:, b] P[b, b]^+ P[b, :]``
        of the covariance left by the blocks before, a block Cholesky), in the order sensor-
        error terms, biases, motion and sea, anti-alias states (a level IMU's bias holds
        ``T_az g``, and the anti-alias states start from the motion: split by block alone,
        those correlations would be large parts of opposite sign)."""
        left = np.array(self.filt.kf.P, float, copy=True)
        order = {name: block for name, block in self._blocks()}
        for name in ('sensor-error terms', 'biases', 'motion and sea states',
                     'anti-alias states'):
            block = order.get(name)
            if block is None or block.stop <= block.start:
                continue
            columns = left[:, block]
            part = columns @ np.linalg.pinv(left[block, block], hermitian=True) @ columns.T
            self.parts[f'start: {name}'] = part
            left = left - part
        # Round-off only (the blocks cover every state); kept so that the parts sum to P.
        self.parts['start: round-off'] = left

    def _process_split(self, dt):
        """{name: Q_i} of each noise input alone for a step of dt at the damping in force."""
        f = self.filt
        key = (round(float(dt), 12), f._damping_key())
        if key not in self._splits:
            A, G, _, _ = f.continuous_matrices()
            inputs = []
            for j, label in enumerate(f.model.dof_labels):
                inputs.append((f'process: sea force on {label}', [f.slice_eta_rate.start + j]))
                inputs.append((f'process: drift force on {label}', [f.slice_e_rate.start + j]))
            inputs.append(('process: accelerometer bias walk',
                           list(range(f.slice_accel_bias.start, f.slice_accel_bias.stop))))
            inputs.append(('process: gyro bias walk',
                           list(range(f.slice_gyro_bias.start, f.slice_gyro_bias.stop))))
            split = {}
            for name, columns in inputs:
                Gi = np.zeros_like(G)
                Gi[:, columns] = G[:, columns]
                if np.any(Gi):
                    split[name] = block_van_loan(A, Gi, dt)[1]
            self._splits[key] = split
        return self._splits[key]

    def _reading_kinds(self):
        f = self.filt
        n_a, n_g = len(f.accel_channels), len(f.gyro_channels)
        return [('readings: accelerometer noise', slice(0, n_a)),
                ('readings: gyro noise', slice(n_a, n_a + n_g)),
                ('readings: stroke potentiometer noise', slice(n_a + n_g, f.dim_z))]

    # -- the hooks ---------------------------------------------------------------------------

    def _on_transition(self, dt):
        self._dt = dt
        return self._transition(dt)

    def _predict(self, *args, F=None, Q=None, **kwargs):
        if not self.parts:
            self._start()
        split = self._process_split(self._dt)
        other = np.array(Q, float, copy=True)
        for name in self.parts:
            self.parts[name] = F @ self.parts[name] @ F.T
        for name, Qi in split.items():
            self.parts[name] = self.parts.get(name, 0.0) + Qi
            other -= Qi
        self.parts[OTHER_PROCESS_NOISE] = self.parts.get(OTHER_PROCESS_NOISE, 0.0) + other
        return self._kf_predict(*args, F=F, Q=Q, **kwargs)

    def _update(self, z, R=None, H=None):
        if not self.parts:
            self._start()
        result = self._kf_update(z, R=R, H=H)
        kf = self.filt.kf
        K = kf.K
        I_KH = np.eye(kf.dim_x) - K @ H
        for name in self.parts:
            self.parts[name] = I_KH @ self.parts[name] @ I_KH.T
        white = self.filt.R
        for name, rows in self._reading_kinds():
            Ri = np.zeros_like(white)
            Ri[rows, rows] = white[rows, rows]
            self.parts[name] = self.parts.get(name, 0.0) + K @ Ri @ K.T
        name = 'readings: bilinear sensor-error and censored readings'
        self.parts[name] = self.parts.get(name, 0.0) + K @ (R - white) @ K.T
        return result

    def _on_step(self, t, *args, **kwargs):
        x = self._step(t, *args, **kwargs)
        if t >= self.average_from:
            s = self.states
            for name, part in self.parts.items():
                self._diag_sums[name] = self._diag_sums.get(name, 0.0) + np.diag(part)[s]
            self._total_sum += np.diag(self.filt.kf.P)[s]
            self.steps_averaged += 1
        return x

    # -- what it says ------------------------------------------------------------------------

    def closure(self):
        """max |sum of the parts - P| / max |P|: round-off if the budget holds the run."""
        P = self.filt.kf.P
        return float(np.max(np.abs(sum(self.parts.values()) - P)) / np.max(np.abs(P)))

    def shares(self, states=None):
        """{name: (len(states),)} each part's share of the variance of ``states`` now."""
        s = self.states if states is None else np.asarray(states, int)
        total = np.diag(self.filt.kf.P)[s]
        return {name: np.diag(part)[s] / total for name, part in self.parts.items()}

    def average_shares(self):
        """{name: (len(states),)} each part's time-averaged variance over the average of the
        total (from ``average_from``): the shares of the mean P that NEES divides by."""
        if not self.steps_averaged:
            raise ValueError(f'no step at or after average_from={self.average_from!r} s')
        return {name: total / self._total_sum for name, total in self._diag_sums.items()}

    def table(self, labels=None, threshold=0.01):
        """A text table of :meth:`average_shares` (parts below ``threshold`` everywhere
        left out), one column per state of ``states``."""
        shares = self.average_shares()
        if labels is None:
            names = list(self.filt.model.dof_labels)
            # The displacements, then their rates ('), then any other state by index.
            names += [f"{name}'" for name in names]
            labels = [names[i] if i < len(names) else f'x[{i}]' for i in self.states]
        width = max(len(k) for k in shares)
        lines = [' ' * width + ''.join(f'{lab[:12]:>13}' for lab in labels)]
        for name, share in shares.items():
            if np.max(np.abs(share)) >= threshold:
                lines.append(f'{name:<{width}}' + ''.join(f'{v:13.3f}' for v in share))
        return '\n'.join(lines)
