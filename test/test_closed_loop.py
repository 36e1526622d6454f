"""Closed loop in the core: a semi-active law from estimated states against the best passive.

One seeded case of bench/bench_control.py, shortened: the Fridsma cabin in regular head waves
at Fr 1.2; the clipped-optimal law (control weight 0.1) on the state filter's estimate
(emulated mems_16g IMUs and potentiometers) against the paper's passive 9 N s/m.
"""
import dataclasses

import numpy as np

from sealab_ros.core import closed_loop as cl
from sealab_ros.core.damper_laws import dissipated_power
from sealab_ros.core.scenario import load_scenario, sea_record


def test_best_law_from_estimated_states_beats_best_passive():
    sc = dataclasses.replace(load_scenario('fridsma_regular_head'), duration=12.0)
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    since = sc.ramp_time + 2.0
    passive, _ = cl.run_passive(model, t, u, ud, damping=np.full(2, 9.0), since=since)
    law, result = cl.run_law(model, cl.lqr_spec(model, control_weight=0.1), 'estimate', t, u,
                             ud, sc.control_every, sc.internal_dt, since=since, scenario=sc,
                             seed=sc.seed)
    cut = 1.0 - law.accel_rms / passive.accel_rms
    print(f'\nclipped-optimal from the estimate: RMS cabin a_z {law.accel_rms:.3f} m/s^2 vs '
          f'passive 9 N s/m {passive.accel_rms:.3f} ({100 * cut:+.1f} %), end-stop hits '
          f'{law.end_stop_hits} vs {passive.end_stop_hits}, heave-rate estimate error '
          f'{law.heave_rate_error * 1e3:.1f} mm/s')
    assert cut > 0.2
    assert law.end_stop_hits <= passive.end_stop_hits
    # The commands stayed in the damper range and the damper only dissipated.
    assert np.all(result.damping >= model.sus_c_min) and np.all(result.damping <= model.sus_c_max)
    assert np.all(dissipated_power(result.damping, result.stroke_rate) <= 0.0)
    assert law.heave_rate_error < 0.02


def test_constant_damping_outside_the_damper_range_is_refused_and_a_law_saturates():
    """A constant damping argument outside [c_min, c_max] would run silently at the range's
    end: refused, naming the value and the range. A controller's command saturates (the
    valve's limit)."""
    import pytest
    from sealab_ros.core.errors import InputError
    from sealab_ros.core.simulate import simulate
    sc = dataclasses.replace(load_scenario('default'), duration=1.0)
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    high = model.sus_c_max + 1.0
    with pytest.raises(InputError, match='range') as refused:
        simulate(model, t, u, ud, damping=high)
    assert str(float(high[0])) in str(refused.value)
    inside = simulate(model, t, u, ud, damping=model.sus_c_max, output_every=10)
    saturated = simulate(model, t, u, ud, output_every=10, control_every=sc.control_every,
                         controller=lambda t, x, state: 10.0 * model.sus_c_max)
    np.testing.assert_array_equal(saturated.damping, np.broadcast_to(
        model.sus_c_max, saturated.damping.shape))
    np.testing.assert_allclose(saturated.q, inside.q, rtol=1e-9, atol=1e-12)
