"""Hydrodynamic coefficients of hulls and pontoons from a boundary-element solver.

- :mod:`sealab_ros.hydro.geometry`: the validated hull geometry of a vessel file
  (``hull_geometry``), no solver needed.
- :mod:`sealab_ros.hydro.coefficients`: the cache file (``VESSEL.hydro.npz`` next to the vessel
  file), interpolation over frequency and the state-space fit of the radiation memory for the
  Cummins equation. numpy and scipy only: shipped caches are read without the solver.
- :mod:`sealab_ros.hydro.cummins`: linear time-domain runs of a vessel with radiation states.
- :mod:`sealab_ros.hydro.bem`: meshes and the Capytaine solve that writes a cache; needs the
  optional extra (``pip install .[hydro]``).

``python -m sealab_ros.hydro VESSEL`` recomputes a vessel's cache.
"""
