"""Seakeeping summary of one run (offline or from a bag): the numbers a naval architect reads.

RMS and peak cabin vertical and lateral acceleration (g) at the cabin's centre of gravity, RMS
roll and pitch (deg), suspension stroke use and end-stop hits, the NORDFORSK 1987 criteria for a
fast small craft (Table 5 of 002_27ad999bc35a5c10.txt), ISO 2631-1 weighted vertical
acceleration, MSDV and MSI, and the measured sea against the scenario's.
"""
import math

import numpy as np

from sealab_ros.core import seakeeping

RAD2DEG = 180.0 / math.pi


def cabin_motion(result):
    """(vertical acceleration, lateral acceleration, roll, pitch) histories at the cabin cg."""
    model = result.model
    body = model.spec.body(model.spec.cabin)
    kin = model.point_kinematics(body.name, body.cg)
    a_z = result.a @ kin.vertical_q
    roll = result.q @ kin.roll_q
    pitch = result.q @ kin.pitch_q
    # Lateral acceleration felt at the cg: sway acceleration plus the gravity component of roll.
    a_y = result.a @ kin.sway_q + model.gravity * roll
    return a_z, a_y, roll, pitch


def summarise(result, scenario=None, skip_s=None):
    """Dict of headline figures; the first ``skip_s`` seconds (default: the ramp) are left out."""
    if skip_s is None:
        skip_s = scenario.ramp_time if scenario is not None else 0.0
    # t is increasing, so what is kept is a tail: a slice (views), not a mask (copies).
    start = int(np.searchsorted(result.t, result.t[0] + skip_s, side='left'))
    keep = slice(start if result.t.size - start >= 16 else 0, None)
    t = result.t[keep]
    a_z, a_y, roll, pitch = (x[keep] for x in cabin_motion(result))
    model = result.model
    out = {
        'vessel': model.name,
        'cabin_body': model.spec.cabin,
        'solver': result.solver,
        'simulated_s': float(result.t[-1] - result.t[0]),
        'wall_s': float(result.wall_time),
        'rms_vertical_accel_g': float(seakeeping.in_g(seakeeping.rms(a_z - a_z.mean()))),
        'peak_vertical_accel_g': float(seakeeping.in_g(np.max(np.abs(a_z - a_z.mean())))),
        'rms_lateral_accel_g': float(seakeeping.in_g(seakeeping.rms(a_y - a_y.mean()))),
        'rms_roll_deg': float(seakeeping.rms(roll - roll.mean()) * RAD2DEG),
        'rms_pitch_deg': float(seakeeping.rms(pitch - pitch.mean()) * RAD2DEG),
        'strokes': {},
        'end_stop_hits': {name: int(h) for name, h in
                          zip(model.suspension_names, result.end_stop_hits)},
        'contact_dry_fraction': {name: float(1.0 - w) for name, w in
                                 zip(model.contact_names,
                                     np.count_nonzero(result.contact_wet[keep], axis=0)
                                     / len(t))}
        if len(model.contact_names) else {},
    }
    for i, name in enumerate(model.suspension_names):
        s = result.stroke[keep, i]
        out['strokes'][name] = {'rms_m': float(seakeeping.rms(s - s.mean())),
                                'max_abs_m': float(np.abs(s).max())}
    if len(t) > 64:
        out['iso2631_wk_rms_ms2'] = float(seakeeping.weighted_rms(t, a_z, 'wk'))
        try:
            out['msdv_z_ms15'] = float(seakeeping.motion_sickness_dose_value(t, a_z))
            out['msi_percent_iso'] = float(seakeeping.msi_iso2631(out['msdv_z_ms15']))
        except ValueError:
            pass
        measured = {'rms_vertical_accel_bridge_g': out['rms_vertical_accel_g'],
                    'rms_lateral_accel_bridge_g': out['rms_lateral_accel_g'],
                    'rms_roll_deg': out['rms_roll_deg']}
        out['nordforsk_fast_small_craft'] = seakeeping.nordforsk_assessment(measured)
        if model.n_probes and scenario is not None and scenario.sea.get('type') not in (
                'impact', 'regular') and (t[-1] - t[0]) > 20 * _tp_guess(scenario):
            # The sea at the first probe, as the vessel meets it (encounter frequency).
            eta = result.inputs[keep, 0]
            out['sea_measured'] = seakeeping.measured_hs_tp(t, eta)
    return out


def _tp_guess(scenario):
    return float(scenario.sea.get('tp', 2.0))


def format_summary(summary, scenario=None):
    """Plain-text table of a summary dict."""
    lines = []
    add = lines.append
    add(f'vessel {summary["vessel"]} (cabin: {summary["cabin_body"]}), solver '
        f'{summary["solver"]}, {summary["simulated_s"]:.1f} s simulated in '
        f'{summary["wall_s"]:.2f} s wall')
    if scenario is not None:
        add(f'sea: {scenario.sea}')
    add(f'  RMS cabin vertical acceleration   {summary["rms_vertical_accel_g"]:.4f} g '
        f'(peak {summary["peak_vertical_accel_g"]:.4f} g)')
    add(f'  RMS cabin lateral acceleration    {summary["rms_lateral_accel_g"]:.4f} g')
    add(f'  RMS roll / pitch                  {summary["rms_roll_deg"]:.3f} / '
        f'{summary["rms_pitch_deg"]:.3f} deg')
    if 'iso2631_wk_rms_ms2' in summary:
        add(f'  ISO 2631-1 Wk weighted RMS        {summary["iso2631_wk_rms_ms2"]:.4f} m/s^2')
    if 'msdv_z_ms15' in summary:
        add(f'  MSDV_z / MSI (ISO, mixed pop.)     {summary["msdv_z_ms15"]:.3f} m/s^1.5 / '
            f'{summary["msi_percent_iso"]:.2f} %')
    for name, stroke in summary['strokes'].items():
        add(f'  stroke {name:<22} RMS {stroke["rms_m"] * 1000:7.2f} mm, max '
            f'{stroke["max_abs_m"] * 1000:7.2f} mm, end-stop hits '
            f'{summary["end_stop_hits"][name]}')
    for row in summary.get('nordforsk_fast_small_craft', []):
        add(f'  NORDFORSK {row["label"]:<40} {row["measured"]:.4f} <= {row["limit"]:g} '
            f'{row["unit"]}: {"pass" if row["passed"] else "FAIL"}')
    if 'sea_measured' in summary:
        sea = summary['sea_measured']
        add(f'  sea at first probe: Hs {sea["hs"]:.3f} m, Tp (encounter) {sea["tp"]:.3f} s')
    return '\n'.join(lines)


def plot_time_histories(result, path, title=''):
    """PNG of cabin heave, roll/pitch, acceleration and strokes, like the papers' figures."""
    from sealab_ros.core.figures import pyplot
    plt = pyplot()
    a_z, a_y, roll, pitch = cabin_motion(result)
    model = result.model
    body = model.spec.body(model.spec.cabin)
    z, _ = result.point_motion(body.name, body.cg)
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    axes[0].plot(result.t, z, label=f'{body.name} heave')
    if model.n_probes:
        axes[0].plot(result.t, result.inputs[:, 0], lw=0.8, alpha=0.7,
                     label=f'sea at {model.probe_names[0]}')
    axes[0].set_ylabel('m')
    axes[0].legend(loc='upper right')
    axes[1].plot(result.t, np.degrees(roll), label='roll')
    axes[1].plot(result.t, np.degrees(pitch), label='pitch')
    axes[1].set_ylabel('deg')
    axes[1].legend(loc='upper right')
    axes[2].plot(result.t, a_z / 9.80665, label='vertical acceleration')
    axes[2].set_ylabel('g')
    axes[2].legend(loc='upper right')
    for i, name in enumerate(model.suspension_names):
        axes[3].plot(result.t, result.stroke[:, i] * 1000, label=f'{name} stroke')
    axes[3].set_ylabel('mm')
    axes[3].set_xlabel('time (s)')
    if model.suspension_names:
        axes[3].legend(loc='upper right')
    fig.suptitle(title or model.name)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
