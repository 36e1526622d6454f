"""The non-causal semi-active bound: its forward model is the core's, its gradient is exact, its
schedule stays in the damper's range and it is never worse than passive or a causal law.

Short records (a few seconds) of the bench cases, so each test runs in seconds.
"""
import dataclasses

import numpy as np
import pytest

from sealab_ros.core import closed_loop as cl
from sealab_ros.core import semi_active_bound as sab
from sealab_ros.core.errors import InputError
from sealab_ros.core.scenario import load_scenario, sea_record


def short_case(name, duration, since=1.0, **kwargs):
    sc = dataclasses.replace(load_scenario(name), duration=duration)
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    keep = int(round(duration / sc.internal_dt)) + 1
    t, u, ud = t[:keep], u[:keep], ud[:keep]
    problem = sab.ScheduleProblem(model, t, u, ud, since, sc.control_every, **kwargs)
    return sc, model, t, u, ud, problem


@pytest.fixture(scope='module')
def impact():
    # 0.8 Hz large heave: the hulls leave the water (lift-off modes switch) and, with a
    # 0.1 m stroke margin, the penalty is active: every piece of the gradient is exercised.
    return short_case('rescue_impact_large_heave', 4.0, stroke_margin=0.1)


@pytest.fixture(scope='module')
def jonswap():
    return short_case('default', 6.0, since=4.0)


def random_schedule(problem, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(problem.c_min, problem.c_max, (problem.n_blocks, problem.n_s))


@pytest.mark.parametrize('case', ['impact', 'jonswap'])
def test_adjoint_gradient_equals_finite_differences(case, request):
    *_, problem = request.getfixturevalue(case)
    c = random_schedule(problem, 3)
    J, grad, traj = problem.objective(c)
    assert np.any(traj.mode_k[:, problem.n_s:] == sab.OFF)     # lift-off is in play
    if case == 'impact':
        assert problem.cost_terms(traj)[1] > 0.0                 # so is the stroke penalty
    rng = np.random.default_rng(4)
    for _ in range(2):
        direction = rng.standard_normal(c.shape)
        h = 1e-3
        fd = (problem.objective(c + h * direction)[0]
              - problem.objective(c - h * direction)[0]) / (2 * h)
        assert fd == pytest.approx(float(np.sum(grad * direction)), rel=1e-5)
    # Single components too: one block early, one late.
    for block, i in ((5, 0), (problem.n_blocks - 3, 1)):
        e = np.zeros_like(c)
        e[block, i] = 1.0
        h = 1e-2
        fd = (problem.objective(c + h * e)[0] - problem.objective(c - h * e)[0]) / (2 * h)
        assert fd == pytest.approx(grad[block, i], rel=1e-5, abs=1e-12 * abs(J))


@pytest.mark.parametrize('case', ['impact', 'jonswap'])
def test_forward_model_is_the_cores(case, request):
    sc, model, t, u, ud, problem = request.getfixturevalue(case)
    # A constant schedule is simulate(damping=c) / run_passive.
    c = np.full(model.n_suspensions, 294.0)
    traj = problem.forward(np.broadcast_to(c, (problem.n_blocks, problem.n_s)))
    fig, result = cl.run_passive(model, t, u, ud, damping=c, since=problem.since,
                                 output_every=1)
    cabin = model.spec.body(model.spec.cabin)
    _, a = result.point_motion(cabin.name, cabin.cg)
    scale = np.sqrt(np.mean(a ** 2))
    assert np.max(np.abs(traj.accel - a)) < 1e-9 * scale
    assert np.sqrt(problem.cost_terms(traj)[0]) == pytest.approx(fig.accel_rms, rel=1e-9)
    assert problem.end_stop_hits(traj) == fig.end_stop_hits
    # A varying schedule is the core's run of that schedule.
    schedule = random_schedule(problem, 5)
    traj = problem.forward(schedule)
    fig, result = sab.resimulate(model, t, u, ud, schedule, sc.control_every, problem.since,
                                 output_every=1)
    _, a = result.point_motion(cabin.name, cabin.cg)
    assert np.max(np.abs(traj.accel - a)) < 1e-9 * scale
    assert np.max(np.abs(traj.x[:, :model.n] - result.q)) < 1e-9 * np.abs(result.q).max()
    assert problem.end_stop_hits(traj) == fig.end_stop_hits
    np.testing.assert_allclose(result.damping[:-1], schedule[problem.block[:-1]])


def test_optimiser_stays_in_range_and_beats_passive_and_a_law(jonswap):
    sc, model, t, u, ud, problem = jonswap
    every = sc.control_every
    passive = {c: cl.run_passive(model, t, u, ud, damping=np.full(2, c), since=problem.since)[0]
               for c in (221.0, 294.0)}
    spec = {'law': 'hybrid', 'alpha': 0.5, 'gain': 2.0 * float(model.sus_c_max.max())}
    law, result = cl.run_law(model, spec, 'truth', t, u, ud, every, sc.internal_dt,
                             since=problem.since, scenario=sc, seed=sc.seed, output_every=every)
    law_schedule = sab.schedule_of_run(result, problem.n_blocks, every, every)
    # A start far outside the range is clipped, not used as is.
    wild = np.where(np.arange(problem.n_blocks)[:, None] % 2, 1e5, -1e5) * np.ones((1, 2))
    starts = {'passive 294': np.full((problem.n_blocks, 2), 294.0), 'wild': wild,
              'law hybrid': law_schedule}
    bound = sab.semi_active_bound(problem, starts, maxiter=15)
    assert np.all(bound.schedule >= model.sus_c_min) and np.all(bound.schedule <= model.sus_c_max)
    assert bound.forward_mismatch < 1e-9
    assert bound.core_accel_rms_full == pytest.approx(bound.accel_rms, rel=1e-9)
    # Judged as closed_loop.figures judges (output every 10 steps), like the causal runs.
    law10, _ = cl.run_law(model, spec, 'truth', t, u, ud, every, sc.internal_dt,
                          since=problem.since, scenario=sc, seed=sc.seed)
    assert bound.figures.accel_rms < min(f.accel_rms for f in passive.values())
    assert bound.figures.accel_rms <= law10.accel_rms
    assert bound.figures.end_stop_hits <= min(f.end_stop_hits for f in passive.values())
    for info in bound.starts.values():
        assert info['objective'] <= info['initial_objective']


def test_law_schedule_replay_is_the_law_run(jonswap):
    sc, model, t, u, ud, problem = jonswap
    every = sc.control_every
    spec = cl.lqr_spec(model, control_weight=0.01)
    law, result = cl.run_law(model, spec, 'truth', t, u, ud, every, sc.internal_dt,
                             since=problem.since, scenario=sc, seed=sc.seed, output_every=every)
    schedule = sab.schedule_of_run(result, problem.n_blocks, every, every)
    replay, _ = sab.resimulate(model, t, u, ud, schedule, every, problem.since,
                               output_every=every)
    assert replay.accel_rms == pytest.approx(law.accel_rms, rel=1e-9)


def test_bad_arguments_are_refused(jonswap):
    sc, model, t, u, ud, problem = jonswap
    with pytest.raises(InputError):
        problem.forward(np.zeros((problem.n_blocks + 1, 2)))
    with pytest.raises(InputError):
        sab.ScheduleProblem(model, t, u, ud, t[-1] + 1.0, sc.control_every)
    with pytest.raises(InputError):
        sab.ScheduleProblem(model, t, u, ud, 1.0, 0)
    with pytest.raises(InputError):
        sab.ScheduleProblem(model, t, u[:, :2], ud, 1.0, sc.control_every)
    with pytest.raises(InputError):
        sab.semi_active_bound(problem, {})
