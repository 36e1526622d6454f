"""Offline filter trials: a scenario's seeded core run sampled at the filter step, and the state
filter and emulated sensors the state_estimator node builds for it.

The estimator's tests and benches (``test/test_state_filter.py``, ``bench/bench_state_filters.py``,
``bench/bench_filter_consistency.py``, ``bench/bench_ukf_transform.py``) all run this sequence;
one copy keeps them measuring the same thing. The filter is fitted to the scenario's *design*
sea (``scenario.design_sea_record``), never to the realisation the plant runs.
"""
import dataclasses
import typing

import numpy as np

from sealab_ros.core import state_filter as sf
from sealab_ros.core.scenario import Scenario, design_sea_record, load_scenario, sea_record
from sealab_ros.core.simulate import SimulationResult, simulate


class CoreRun(typing.NamedTuple):
    """A seeded core run at the filter step and what a filter of it needs."""

    scenario: Scenario
    model: object               # VesselModel
    result: SimulationResult    # kept every control period
    dt: float                   # filter step, s
    mounts: list                # IMU mounts the scenario reads
    design_u: np.ndarray        # design sea at the internal step (the filter's fit)
    design_ud: np.ndarray


def core_run(scenario, duration=None, seed=None, sea=None):
    """CoreRun of ``scenario`` (a name, a path or a Scenario) with ``duration`` (s), ``seed``
    (None: the scenario's own) and ``sea`` (changes to its sea dict) replaced."""
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    changes = {}
    if duration is not None:
        changes['duration'] = float(duration)
    if seed is not None:
        changes['seed'] = int(seed)
    if sea:
        changes['sea'] = {**sc.sea, **sea}
    sc = dataclasses.replace(sc, **changes)
    model = sc.model()
    t, u, ud, _ = sea_record(sc, model)
    result = simulate(model, t, u, ud, output_every=sc.control_every)
    _, design_u, design_ud, _ = design_sea_record(sc, model)
    return CoreRun(sc, model, result, sc.control_every * sc.internal_dt,
                   list(sc.imus or model.mount_names), design_u, design_ud)


def trial_sensors(run, filt):
    """The SensorEmulator of ``run`` (its seed, IMU preset and stroke noise) with the stroke
    range of ``filt``'s potentiometers."""
    sc = run.scenario
    return sf.SensorEmulator(run.model, 1.0 / run.dt, run.mounts, sc.imu_preset, seed=sc.seed,
                             stroke_noise_std=sc.stroke_noise_std,
                             stroke_range=(filt.stroke_low, filt.stroke_high))


def trial_filter(run, kind='auto', told_of_ramp=True, **options):
    """(filter, sensors, kind chosen, lift-off fraction): ``state_ukf.make_state_filter`` as
    the estimator node calls it for ``run`` (told of the start-up ramp unless
    ``told_of_ramp`` is False; ``options`` go to the filter), and its sensors."""
    from sealab_ros.core import state_ukf      # state_ukf builds on state_filter
    sc = run.scenario
    filt, chosen, fraction = state_ukf.make_state_filter(
        run.model, run.dt, run.design_u, run.design_ud, sc.internal_dt, kind=kind,
        mounts=run.mounts, imu=sc.imu_preset, stroke_noise_std=sc.stroke_noise_std,
        sea_ramp_time=sc.ramp_time if told_of_ramp else 0.0, **options)
    return filt, trial_sensors(run, filt), chosen, fraction
