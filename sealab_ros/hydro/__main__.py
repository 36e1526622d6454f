"""``python -m sealab_ros.hydro VESSEL [GEOMETRY ...]``: (re)compute a vessel's BEM caches.

Reads the vessel file's ``hull_geometry`` section, solves each geometry with Capytaine (the
``hydro`` extra) and writes its cache next to the vessel file. Prints one line per frequency and
a summary of the radiation fit the Cummins option would use.
"""
import argparse
import os
import sys

import numpy as np

from sealab_ros.core.errors import InputError


def main(argv=None):
    parser = argparse.ArgumentParser(prog='python -m sealab_ros.hydro', description=__doc__)
    parser.add_argument('vessel', help='shipped vessel name or path to a vessel file')
    parser.add_argument('geometry', nargs='*', help='geometries to compute (default: all)')
    parser.add_argument('--output-dir', help='write caches here instead of next to the file')
    args = parser.parse_args(argv)
    try:
        return _run(args)
    except InputError as error:
        print(f'error: {error}', file=sys.stderr)
        return 2


def _run(args):
    from sealab_ros.core.vessel_file import load_vessel
    spec = load_vessel(args.vessel)
    geometries = spec.hull_geometry or {}
    if not geometries:
        raise InputError(spec.path, 'hull_geometry', None,
                         'is needed to compute coefficients (see sealab_ros/hydro/geometry.py)')
    chosen = args.geometry or sorted(geometries)
    for name in chosen:
        if name not in geometries:
            raise InputError(spec.path, 'geometry', name,
                             f'must be one of: {", ".join(sorted(geometries))}')
    try:
        from sealab_ros.hydro import bem
    except ImportError as error:        # the extra is not installed: say how to get it
        print(f'error: {error}', file=sys.stderr)
        return 3
    from sealab_ros.hydro.coefficients import fit_radiation, write_coefficients
    folder = args.output_dir or os.path.dirname(os.path.abspath(spec.path))
    for name in chosen:
        shape = geometries[name]
        body = spec.body(shape['body'])
        print(f'{spec.name}: {name} ({shape["shape"]}, body {body.name}), '
              f'{shape["frequencies"][2]} frequencies {shape["frequencies"][0]:g}..'
              f'{shape["frequencies"][1]:g} rad/s', flush=True)

        def progress(i, count, omega, seconds):
            print(f'  [{i:3d}/{count}] omega {omega:7.3f} rad/s  {seconds:7.1f} s', flush=True)
        coefficients = bem.compute_coefficients(
            shape, rho=spec.water_density, g=spec.gravity, rotation_height=body.cg[2],
            progress=progress, name=f'{spec.name}.{name}')
        path = write_coefficients(os.path.join(folder, shape['file']), coefficients)
        meta = coefficients.metadata
        print(f'  mesh {meta["mesh_faces"]} panels + lid {meta["lid_faces"]}, '
              f'{meta["solve_seconds"]:.1f} s; wrote {path}')
        for warning in implausible(coefficients):
            print(f'  warning: {warning}', flush=True)
        fit = fit_radiation(coefficients, [d for d in coefficients.dofs if d in body.dofs])
        for key, error in fit.errors.items():
            print(f'  radiation fit {key[0]}-{key[1]}: order {fit.orders[key]}, '
                  f'rms error {100 * error:.2f} %')
    return 0


def implausible(coefficients):
    """Diagonal added mass or damping below zero: irregular-frequency or mesh trouble.

    Seen with the pontoon at 0.03 m panels and a lid placed for omega_max = 17.5 rad/s: at
    15.3 rad/s A33 = 2 kg and B33 = -68 N s/m (a 0.022 m mesh gives 70 kg and 66 N s/m).
    """
    out = []
    for j, dof in enumerate(coefficients.dofs):
        a = coefficients.added_mass[:, j, j]
        b = coefficients.radiation_damping[:, j, j]
        scale = max(np.abs(a).max(), 1e-12), max(np.abs(b).max(), 1e-12)
        for name, values, size in (('added mass', a, scale[0]), ('damping', b, scale[1])):
            bad = coefficients.omega[values < -1e-3 * size]
            if len(bad):
                out.append(f'{dof} {name} < 0 at omega = '
                           f'{", ".join(f"{w:.3g}" for w in bad)} rad/s: refine the mesh '
                           f'(panel_size) or change the frequency range (lid depth)')
    return out


if __name__ == '__main__':
    sys.exit(main())
