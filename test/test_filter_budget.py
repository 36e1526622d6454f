"""The linear filter's error budget (core/filter_budget.py): its parts sum to the filter's
covariance, each is a covariance, and they say where the Fridsma cabin's heave P comes from."""
import numpy as np
import pytest

from sealab_ros.core import state_filter as sf
from sealab_ros.core.filter_budget import CovarianceBudget

from test_state_filter import scenario_filter

DURATION = 12.0
AVERAGE_FROM = 6.0


def budget_run(**options):
    model, result, filt, sensors, _, _ = scenario_filter('fridsma_cabin', DURATION, 'kf',
                                                         seed=1, **options)
    budget = CovarianceBudget(filt, average_from=AVERAGE_FROM)
    sf.run_filter_offline(filt, result, sensors)
    return model, filt, budget


@pytest.mark.parametrize('options', [
    {},                                                      # the shipped linear filter
    {'disturbance_floor': 0.0, 'antialias_states': True, 'antialias_noise': 'state'},
], ids=['shipped', 'coloured-noise'])
def test_budget_parts_sum_to_the_covariance_and_are_covariances(options):
    model, filt, budget = budget_run(**options)
    print(f'\n{budget.table()}')
    assert budget.closure() < 1e-9
    for name, part in budget.parts.items():
        scale = np.max(np.abs(filt.kf.P))
        assert np.allclose(part, part.T, atol=1e-12 * scale), name
        assert np.linalg.eigvalsh(0.5 * (part + part.T)).min() > -1e-9 * scale, name
    shares = budget.average_shares()
    assert np.allclose(sum(shares.values()), 1.0, atol=1e-9)
    # The consider states (the IMUs' scale factors and misalignments) are never corrected
    # and have no process noise: all of their variance is their start-up prior's.
    consider = filt.considered_states
    assert len(consider)
    now = budget.shares(consider)
    assert np.allclose(now['start: sensor-error terms'], 1.0, atol=1e-9)
    assert all(np.allclose(v, 0.0, atol=1e-9) for k, v in now.items()
               if k != 'start: sensor-error terms')


def test_budget_locates_the_fridsma_heave_allowance(monkeypatch):
    # docs/estimator.md item 24: on the regular sea, under the coloured-noise filter (1 %
    # drift, as its ensembles run), the
    # hull heave's P is mostly the sea force model's own allowance (its resonator's skirt
    # below the encounter frequency, which a regular sea has not), not the readings' noise.
    monkeypatch.setattr(sf, 'DRIFT_FRACTION', 0.01)
    model, filt, budget = budget_run(disturbance_floor=0.0, antialias_states=True,
                                     antialias_noise='state')
    heave = model.dof_index('hull.heave')
    shares = {k: v[heave] for k, v in budget.average_shares().items()}
    sea = shares['process: sea force on hull.heave']
    readings = sum(v for k, v in shares.items() if k.startswith('readings:'))
    print(f'\nhull heave P: sea force {sea:.3f}, readings {readings:.3f}')
    assert max(shares, key=shares.get) == 'process: sea force on hull.heave'
    assert sea > 1.5 * readings
