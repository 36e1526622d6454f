"""Hydrodynamic coefficients of a hull shape with Capytaine (the ``hydro`` extra).

Linear potential flow, zero forward speed, infinite depth: Capytaine's BEM solver (Ancellin &
Dias 2019, "Capytaine: a Python-based linear potential flow solver", J. Open Source Softw. 4(36)
1341) with its default Delhommeau Green function. A lid on the interior waterplane removes the
irregular frequencies (extended boundary integral equation, Lee, Newman & Zhu 1996, Int. J.
Numer. Methods Fluids 23(7)). A(0) and A(inf) are solved at those limits directly.

Everything here builds on :mod:`capytaine`; the result is written with
:func:`sealab_ros.hydro.coefficients.write_coefficients` and read back without it.
"""
import datetime
import math
import time

import numpy as np

from sealab_ros.hydro.coefficients import DOF_NAMES, HydroCoefficients

try:
    import capytaine as cpt
except ImportError as error:  # the extra is optional: say how to get it
    raise ImportError('sealab_ros.hydro.bem needs Capytaine: pip install .[hydro] '
                      '(or -r requirements-hydro.txt)') from error

_CPT_DOF = {'heave': 'Heave', 'roll': 'Roll', 'pitch': 'Pitch'}
DEFAULT_DIRECTIONS = (0.0, math.pi / 2)     # head (towards +x) and beam (towards +y) seas


def hull_mesh(shape, omega_max=None, g=9.80665):
    """Immersed mesh and interior lid of a validated shape (:mod:`sealab_ros.hydro.geometry`).

    The body is centred on the origin in x and y; its keel is ``draft`` below still water.
    The lid goes as deep as Capytaine's ``lowest_lid_position(omega_max)`` allows (90 % of it):
    a lid right under the waterline left the pontoon's damping ragged around its first irregular
    frequency (11.6 rad/s), one at that depth gave smooth curves.
    """
    r, h = shape['radius'], shape['panel_size']
    centre = (0.0, 0.0, r - shape['draft'])
    if shape['shape'] == 'horizontal_cylinder':
        resolution = (max(2, math.ceil(r / h)), max(8, math.ceil(2 * math.pi * r / h)),
                      max(4, math.ceil(shape['length'] / h)))
        mesh = cpt.mesh_horizontal_cylinder(length=shape['length'], radius=r, center=centre,
                                            resolution=resolution)
    elif shape['shape'] == 'sphere':
        resolution = (max(6, math.ceil(math.pi * r / h)), max(8, math.ceil(2 * math.pi * r / h)))
        mesh = cpt.mesh_sphere(radius=r, center=centre, resolution=resolution)
    else:  # geometry.parse_shape refuses anything else
        raise ValueError(shape['shape'])
    immersed = mesh.immersed_part()
    omega_max = shape['frequencies'][1] if omega_max is None else omega_max
    with np.errstate(invalid='ignore'):   # NaN when every depth would do (long waves only)
        depth = immersed.lowest_lid_position(omega_max, g=g)
    depth = -0.5 * shape['draft'] if not np.isfinite(depth) else max(depth, -0.5 * shape['draft'])
    lid = immersed.generate_lid(z=0.9 * depth)
    return immersed, lid


def floating_body(shape, dofs=DOF_NAMES, rotation_height=0.0, name='hull', omega_max=None,
                  g=9.80665):
    """Capytaine body of a shape with rigid dofs about (0, 0, rotation_height)."""
    mesh, lid = hull_mesh(shape, omega_max, g)
    centre = (0.0, 0.0, float(rotation_height))
    body = cpt.FloatingBody(
        mesh=mesh, lid_mesh=lid, name=name, center_of_mass=centre,
        dofs=cpt.rigid_body_dofs(only=[_CPT_DOF[d] for d in dofs], rotation_center=centre))
    return body


def _matrix(dataset, variable, dofs):
    labels = [_CPT_DOF[d] for d in dofs]
    return dataset[variable].sel(influenced_dof=labels, radiating_dof=labels).values


def compute_coefficients(shape, dofs=DOF_NAMES, rho=1025.0, g=9.80665, rotation_height=0.0,
                         directions=DEFAULT_DIRECTIONS, omegas=None, progress=None, name='hull'):
    """Solve radiation and diffraction over frequency; returns a HydroCoefficients.

    ``omegas`` default to the shape's ``frequencies`` [first, last, count] spaced geometrically.
    ``progress(i, count, omega, seconds)`` is called after each frequency.
    """
    import xarray as xr   # a Capytaine dependency
    dofs = tuple(dofs)
    if omegas is None:
        first, last, count = shape['frequencies']
        omegas = np.geomspace(first, last, count)
    omegas = np.asarray(omegas, float)
    body = floating_body(shape, dofs, rotation_height, name, float(np.max(omegas)), g)
    solver = cpt.BEMSolver()
    labels = [_CPT_DOF[d] for d in dofs]
    common = dict(radiating_dof=labels, rho=[rho], g=[g], water_depth=[np.inf])
    start = time.perf_counter()
    limits = solver.fill_dataset(xr.Dataset(coords=dict(omega=[0.0, np.inf], **common)), body,
                                 progress_bar=False)
    A_limits = _matrix(limits, 'added_mass', dofs)
    added, damping, excitation = [], [], []
    for i, omega in enumerate(omegas):
        ds = solver.fill_dataset(xr.Dataset(coords=dict(omega=[omega],
                                                        wave_direction=list(directions),
                                                        **common)), body, progress_bar=False)
        added.append(_matrix(ds, 'added_mass', dofs)[0])
        damping.append(_matrix(ds, 'radiation_damping', dofs)[0])
        excitation.append(ds['excitation_force'].sel(influenced_dof=labels).values[0])
        if progress is not None:
            progress(i + 1, len(omegas), float(omega), time.perf_counter() - start)
    stiffness = body.compute_hydrostatic_stiffness(rho=rho, g=g)
    stiffness = stiffness.sel(influenced_dof=labels, radiating_dof=labels).values
    metadata = dict(
        geometry={k: (list(v) if isinstance(v, tuple) else v) for k, v in shape.items()},
        rotation_centre=[0.0, 0.0, float(rotation_height)], mesh_faces=int(body.mesh.nb_faces),
        lid_faces=int(body.lid_mesh.nb_faces), solver=f'capytaine {cpt.__version__}',
        green_function=str(solver.exportable_settings.get('green_function')),
        water_depth='infinite',
        forward_speed=0.0, wave_direction_convention='rad, 0 = waves travelling towards +x',
        created=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
        solve_seconds=round(time.perf_counter() - start, 2), name=name)
    return HydroCoefficients(
        omega=omegas, dofs=dofs, added_mass=np.array(added), radiation_damping=np.array(damping),
        added_mass_infinite=A_limits[1], added_mass_zero=A_limits[0],
        wave_direction=np.asarray(directions, float), excitation=np.array(excitation),
        hydrostatic_stiffness=stiffness, rho=float(rho), g=float(g), metadata=metadata)
