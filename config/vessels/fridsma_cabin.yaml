# Fridsma planing hull with a spring-mounted cabin (001_db0d17d84c1baa18.txt).
# Four dofs as equations (12)-(18): hull heave z and pitch theta, cabin heave Z and pitch Theta.
# Origin: hull centre of gravity (0.615 m forward of the transom, Table 1); x forward, z up.
name: fridsma_cabin
source: >-
  Dynamic motions of the cabin mounted on the mono-hull planing boat using suspension system in
  waves (001_db0d17d84c1baa18.txt): equations (12)-(18), Table 1, Table 6
description: >-
  1.5 m Fridsma model A hull (20 deg deadrise) with a 1.23 m cabin on front and rear
  spring-dampers l1 = l2 = 0.36 m from the centres of gravity, K 115 N/m, C 9 N s/m, at Fr 1.2.
# Fr = U / sqrt(g L) = 1.2 with L = 1.5 m -> U = 1.2 * sqrt(9.80665 * 1.5) = 4.603 m/s.
speed: 4.603
cabin: cabin
bodies:
  hull:
    mass: 16.40                     # Table 1, m
    inertia: {pitch: 2.33}          # Table 1, i
    cg: [0.0, 0.0, 0.0]             # Z_cg,hull = 0.0882 m above keel
    dofs: [heave, pitch]
  cabin:
    mass: 16.40                     # Table 1, M
    inertia: {pitch: 2.07}          # Table 1, I
    cg: [0.0, 0.0, 0.4243]          # Z_cg,cabin - Z_cg,hull = 0.5125 - 0.0882 m; same X_cg
    dofs: [heave, pitch]
points:
  cabin_front: {body: cabin, at: [0.36, 0.0, 0.30]}       # l1, Table 6
  cabin_rear: {body: cabin, at: [-0.36, 0.0, 0.30]}       # l2, Table 6
  hull_front: {body: hull, at: [0.36, 0.0, 0.10]}
  hull_rear: {body: hull, at: [-0.36, 0.0, 0.10]}
  # Five bottom strips of 0.24 m over the wetted length (1.2 m from the transom, x = -0.615 m).
  keel_1: {body: hull, at: [0.465, 0.0, -0.0882]}
  keel_2: {body: hull, at: [0.225, 0.0, -0.0882]}
  keel_3: {body: hull, at: [-0.015, 0.0, -0.0882]}
  keel_4: {body: hull, at: [-0.255, 0.0, -0.0882]}
  keel_5: {body: hull, at: [-0.495, 0.0, -0.0882]}
# The strips' damping acts on the surface's own (earth-fixed) vertical velocity, the planing
# strip convention the strip coefficients were fitted with (sealab_ros/fidelity/fridsma.py).
probes:
  strip_1: {at: [0.465, 0.0], rate: earth_fixed}
  strip_2: {at: [0.225, 0.0], rate: earth_fixed}
  strip_3: {at: [-0.015, 0.0], rate: earth_fixed}
  strip_4: {at: [-0.255, 0.0], rate: earth_fixed}
  strip_5: {at: [-0.495, 0.0], rate: earth_fixed}
sensor_mounts:
  cabin_imu: {body: cabin, at: [0.0, 0.0, 0.4243]}
  hull_imu: {body: hull, at: [0.0, 0.0, 0.0]}
elements:
  # Table 6: K = 115 N/m and C = 9 N s/m for each of the two suspensions. Under the cabin's
  # weight the two springs deflect 16.4 * 9.80665 / (2 * 115) = 0.70 m: the model takes that
  # static load up as spring preload and integrates the motion about static equilibrium.
  - type: suspension
    name: suspension_front
    upper: cabin_front
    lower: hull_front
    stiffness: 115.0
    damping: 9.0
    damping_min: 1.0                # semi-active range: not in the paper (assumed 1-60 N s/m)
    damping_max: 60.0
  - type: suspension
    name: suspension_rear
    upper: cabin_rear
    lower: hull_rear
    stiffness: 115.0
    damping: 9.0
    damping_min: 1.0
    damping_max: 60.0
  # Hull hydrodynamics are not in the paper (it uses STAR-CCM+). Planing strip theory in its
  # relative-motion form (Zarnick 1978; Faltinsen 2005 ch. 9): per 0.24 m strip
  # f = k' (eta - w) + c' (D eta/Dt - w'), k' = hydrostatic rho g b dx (724 N/m) plus planing
  # lift, c' = 2-D radiation damping plus the speed term U dm_a/dx. The two values below were
  # FITTED on the bare-hull Table 3 (all 20 heave and pitch double amplitudes) by
  # sealab_ros/fidelity/fridsma.py (calibrate): least squares on log(ours / paper), a coarse
  # grid then Nelder-Mead (scipy.optimize), time domain with lift-off, the contacts fed the
  # earth-fixed surface velocity D eta/Dt as elevation rate; rms log misfit 0.179. k' = 1795.5
  # N/m is 2.48 x the hydrostatic value (k33 = 8978 N/m over the five strips, k55 = sum k x^2
  # = 1036 N m/rad).
  # E3, E5 of (14)-(15) are the sums of k' eta + c' D eta/Dt over the strips. Tables 4 and 7
  # are predicted with these values, nothing else tuned.
  - {type: water_contact, name: bottom_1, point: keel_1, probe: strip_1, stiffness: 1795.5,
     damping: 153.4, lift_off: true}
  - {type: water_contact, name: bottom_2, point: keel_2, probe: strip_2, stiffness: 1795.5,
     damping: 153.4, lift_off: true}
  - {type: water_contact, name: bottom_3, point: keel_3, probe: strip_3, stiffness: 1795.5,
     damping: 153.4, lift_off: true}
  - {type: water_contact, name: bottom_4, point: keel_4, probe: strip_4, stiffness: 1795.5,
     damping: 153.4, lift_off: true}
  - {type: water_contact, name: bottom_5, point: keel_5, probe: strip_5, stiffness: 1795.5,
     damping: 153.4, lift_off: true}
  # Added mass: 2-D high-frequency heave value of a flat section rho pi b^2 / 8 = 36.2 kg/m over
  # the 1.2 m wetted length with a 3-D end reduction of 0.7 (Faltinsen 2005, ch. 7): a33 = 30.4
  # kg; a55 = a33 * mean(x^2) over the strips = 30.4 * 0.1127 = 3.43 kg m^2; a35 = a53 =
  # -a33 * mean(x) = 0.46 kg m (pitch positive bow down, REP 103).
  - type: hydrodynamics
    name: hull_added_mass
    body: hull
    dofs: [heave, pitch]
    added_mass: [[30.4, 0.46], [0.46, 3.43]]
variants:
  bare_hull:
    description: the hull alone (Table 3)
    remove_bodies: [cabin]
  rigid_cabin:
    description: cabin rigidly fixed on the hull (Table 4)
    rigid_joins: [{body: cabin, to: hull}]
    remove_elements: [suspension_front, suspension_rear]
