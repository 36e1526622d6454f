"""The Capytaine path (the ``hydro`` extra) on a shape with a known answer, and the command.

Heaving hemisphere, radius a, in deep water: Hulme (1982), "The wave forces acting on a floating
hemisphere undergoing forced periodic oscillations", J. Fluid Mech. 121, 443-463, table of
mu = A33 / (rho 2/3 pi a^3) and lambda = B33 / (rho 2/3 pi a^3 omega) against Ka = omega^2 a / g
(values as transcribed in LHEEA/Hulme_Heaving_Sphere, comparison/HulmeResult.dat).
The mesh is coarse (about 200 panels, 0.25 a): the tolerances are what that mesh achieves.
"""
import math
import os

import numpy as np
import pytest

cpt = pytest.importorskip('capytaine')   # fallback only: CI installs requirements-hydro.txt

from sealab_ros.hydro import bem  # noqa: E402
from sealab_ros.hydro.__main__ import main  # noqa: E402
from sealab_ros.hydro.coefficients import fit_radiation, read_coefficients  # noqa: E402
from sealab_ros.hydro.geometry import parse_shape  # noqa: E402

RHO, G, RADIUS = 1000.0, 9.81, 1.0
# Ka: (mu, lambda) from Hulme (1982).
HULME = {0.1: (0.8627, 0.1816), 0.5: (0.5861, 0.3391), 1.0: (0.4284, 0.2484),
         2.0: (0.3884, 0.1031)}
HULME_ZERO_FREQUENCY_MU = 0.8310


@pytest.fixture(scope='module')
def hemisphere():
    shape = parse_shape({'shape': 'sphere', 'radius': RADIUS, 'draft': RADIUS,
                         'panel_size': 0.25}, 'test', 'hemisphere')
    ka = np.array(sorted(HULME))
    return bem.compute_coefficients(shape, dofs=('heave',), rho=RHO, g=G,
                                    omegas=np.sqrt(ka * G / RADIUS), directions=(0.0,))


def test_hemisphere_added_mass_and_damping_against_hulme(hemisphere):
    volume = 2.0 / 3.0 * math.pi * RADIUS ** 3
    mu = hemisphere.added_mass[:, 0, 0] / (RHO * volume)
    lam = hemisphere.radiation_damping[:, 0, 0] / (RHO * volume * hemisphere.omega)
    for i, ka in enumerate(sorted(HULME)):
        mu_ref, lam_ref = HULME[ka]
        assert mu[i] == pytest.approx(mu_ref, rel=0.04), ka
        # Damping converges slowest at the shortest wave (pi a long: 12 panels per wavelength).
        assert lam[i] == pytest.approx(lam_ref, rel=0.04 if ka <= 1.0 else 0.10), ka
    assert hemisphere.added_mass_zero[0, 0] / (RHO * volume) == pytest.approx(
        HULME_ZERO_FREQUENCY_MU, rel=0.02)
    # A(Ka) rises again past its minimum near Ka = 1.8; Hulme's last entry, Ka = 10: 0.4771.
    mu_infinite = hemisphere.added_mass_infinite[0, 0] / (RHO * volume)
    assert 0.4771 < mu_infinite < 1.1 * 0.4771


def test_hemisphere_excitation_obeys_haskind_and_hydrostatics(hemisphere):
    """Deep-water Haskind relation for an axisymmetric heaving body (Newman 1962):
    B33 = omega k |X3|^2 / (2 rho g^2); and C33 = rho g pi a^2."""
    k = hemisphere.omega ** 2 / G
    X = np.abs(hemisphere.excitation[:, 0, 0])
    haskind = hemisphere.omega * k * X ** 2 / (2 * RHO * G ** 2)
    assert np.allclose(hemisphere.radiation_damping[:, 0, 0], haskind, rtol=0.08)
    assert hemisphere.hydrostatic_stiffness[0, 0] == pytest.approx(
        RHO * G * math.pi * RADIUS ** 2, rel=0.03)


def test_command_writes_a_cache_that_reads_back(tmp_path, capsys):
    vessel = tmp_path / 'buoy.yaml'
    vessel.write_text(
        'name: buoy\n'
        'bodies:\n'
        '  float: {mass: 2000.0, cg: [0.0, 0.0, 0.0], dofs: [heave]}\n'
        'hull_geometry:\n'
        '  hemisphere: {body: float, shape: sphere, radius: 1.0, draft: 1.0,\n'
        '               panel_size: 0.3, frequencies: [0.5, 4.0, 10]}\n')
    assert main([str(vessel)]) == 0
    out = capsys.readouterr().out
    assert '[ 10/10]' in out and 'radiation fit heave-heave' in out
    cache = read_coefficients(str(tmp_path / 'buoy.hemisphere.hydro.npz'))
    assert cache.dofs == ('heave', 'roll', 'pitch') and len(cache.omega) == 10
    assert cache.metadata['solver'].startswith('capytaine')
    fit = fit_radiation(cache, ['heave'])
    assert fit.errors[('heave', 'heave')] < 0.05
    assert main([str(vessel), 'nonexistent']) == 2
    assert os.path.getsize(tmp_path / 'buoy.hemisphere.hydro.npz') > 0
