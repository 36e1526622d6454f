# Rescue catamaran with a suspended platform (002_27ad999bc35a5c10.txt).
# Four dofs as equation (1): left and right pontoon heave, platform heave and roll.
# Origin: platform centre of gravity projected on the still-water plane; x forward, y left, z up.
name: rescue_catamaran
source: >-
  Investigation of a cabin suspended and articulated rescue vessel in terms of motion reduction
  (002_27ad999bc35a5c10.txt): equation (1), Table 1, section 4 (k = 4500 N/m, c = 294 N s/m at
  zeta 0.6; optimum 221 N s/m)
description: >-
  Two 3.8 m pontoons 1.63 m apart carrying a 43 kg rescue platform on one spring-damper per side.
speed: 0.0
cabin: platform
bodies:
  platform:
    mass: 43.0                      # Table 1, m_2
    inertia: {roll: 22.25}          # Table 1, I (the 4-dof model's theta is roll)
    cg: [0.0, 0.0, 0.55]            # assumed height above the pontoon axes (sets lateral accel.)
    dofs: [heave, roll]
  pontoon_left:
    mass: 53.5                      # Table 1, m_1 (each floating body)
    cg: [0.0, 0.815, 0.0]           # W/2 = 1.63/2 m
    dofs: [heave]
  pontoon_right:
    mass: 53.5
    cg: [0.0, -0.815, 0.0]
    dofs: [heave]
points:
  platform_left: {body: platform, at: [0.0, 0.815, 0.3]}
  platform_right: {body: platform, at: [0.0, -0.815, 0.3]}
  pontoon_left_top: {body: pontoon_left, at: [0.0, 0.815, 0.15]}
  pontoon_right_top: {body: pontoon_right, at: [0.0, -0.815, 0.15]}
  # Three strips per pontoon over the 3.5 m waterline length (centres at 0 and +-1.167 m).
  pontoon_left_bow: {body: pontoon_left, at: [1.167, 0.815, 0.0]}
  pontoon_left_mid: {body: pontoon_left, at: [0.0, 0.815, 0.0]}
  pontoon_left_stern: {body: pontoon_left, at: [-1.167, 0.815, 0.0]}
  pontoon_right_bow: {body: pontoon_right, at: [1.167, -0.815, 0.0]}
  pontoon_right_mid: {body: pontoon_right, at: [0.0, -0.815, 0.0]}
  pontoon_right_stern: {body: pontoon_right, at: [-1.167, -0.815, 0.0]}
# Pontoon hull for the BEM coefficients (python -m sealab_ros.hydro rescue_catamaran, cached in
# rescue_catamaran.hydro.npz). Table 1: hull diameter B_h 0.25 m, waterline length L_w 3.5 m,
# average draft 0.11-0.16 m. Assumed: a circular cylinder with flat ends, half immersed (draft
# 0.125 m = radius), each pontoon alone (no interaction across the 1.63 m spacing).
# Displacement check: 1025 * pi 0.125^2 / 2 * 3.5 = 88 kg per pontoon, 176 kg in all (Table 1:
# 150-220 kg).
hull_geometry:
  pontoon:
    body: pontoon_left
    file: rescue_catamaran.hydro.npz
    shape: horizontal_cylinder
    radius: 0.125
    length: 3.5
    draft: 0.125
    panel_size: 0.022                  # 0.03: damping 6-16 % low from 13 to 20 rad/s
    frequencies: [0.3, 20.0, 32]   # pontoon modes of the model: 16.3 and 17.9 rad/s
probes:
  left_bow: {at: [1.167, 0.815]}
  left_mid: {at: [0.0, 0.815]}
  left_stern: {at: [-1.167, 0.815]}
  right_bow: {at: [1.167, -0.815]}
  right_mid: {at: [0.0, -0.815]}
  right_stern: {at: [-1.167, -0.815]}
sensor_mounts:
  platform_imu: {body: platform, at: [0.0, 0.0, 0.55]}     # tri-axial unit near the platform cg
  pontoon_left_imu: {body: pontoon_left, at: [0.0, 0.815, 0.15]}    # 16 g, on the ski top
  pontoon_right_imu: {body: pontoon_right, at: [0.0, -0.815, 0.15]}
elements:
  - type: suspension
    name: suspension_left
    upper: platform_left
    lower: pontoon_left_top
    stiffness: 4500.0               # section 4, reference stiffness
    damping: 294.0                  # section 4: zeta 0.6 -> 294 N s/m per suspension
    # Semi-active range: not in the paper; a 15:1 range typical of MR/valve dampers this size.
    damping_min: 40.0
    damping_max: 600.0
    # Dynamic stroke to the limit blocks: not given; +-0.15 m reproduces the paper's remark that
    # the 0.25 and 0.4 m impacts hit the blocks at half stiffness. Rubber block ~100 kN/m.
    stroke_limits: [-0.15, 0.15]
    end_stop: {stiffness: 100000.0, damping: 800.0}
  - type: suspension
    name: suspension_right
    upper: platform_right
    lower: pontoon_right_top
    stiffness: 4500.0
    damping: 294.0
    damping_min: 40.0
    damping_max: 600.0
    stroke_limits: [-0.15, 0.15]
    end_stop: {stiffness: 100000.0, damping: 800.0}
  # Pontoon-water stiffness k_s1 of equation (1) is not given. Hydrostatic value: rho g A_wp with
  # a waterline beam equal to the 0.25 m hull diameter at about half immersion (the 0.11-0.16 m
  # draft of Table 1) over L_w = 3.5 m: 1025 * 9.80665 * 0.25 * 3.5 = 8796 N/m per pontoon,
  # split over three strips (2932 N/m each). Static check: 150 kg rests at 84 mm extra immersion.
  - {type: water_contact, name: water_left_bow, point: pontoon_left_bow, probe: left_bow,
     stiffness: 2932.0, damping: 90.0, lift_off: true}
  - {type: water_contact, name: water_left_mid, point: pontoon_left_mid, probe: left_mid,
     stiffness: 2932.0, damping: 90.0, lift_off: true}
  - {type: water_contact, name: water_left_stern, point: pontoon_left_stern, probe: left_stern,
     stiffness: 2932.0, damping: 90.0, lift_off: true}
  - {type: water_contact, name: water_right_bow, point: pontoon_right_bow, probe: right_bow,
     stiffness: 2932.0, damping: 90.0, lift_off: true}
  - {type: water_contact, name: water_right_mid, point: pontoon_right_mid, probe: right_mid,
     stiffness: 2932.0, damping: 90.0, lift_off: true}
  - {type: water_contact, name: water_right_stern, point: pontoon_right_stern, probe: right_stern,
     stiffness: 2932.0, damping: 90.0, lift_off: true}
  # Pontoon heave added mass and radiation damping (equation (1) has neither; the paper drives
  # the pontoons by displacement). Half-immersed circular cylinder, r = 0.125 m, at the pontoon
  # heave frequency omega ~ 9 rad/s (omega^2 r / g ~ 1): a33 ~ 0.65 rho pi r^2 / 2 per metre
  # (Vugts 1968) -> 0.65 * 1025 * 0.0245 * 3.5 = 57 kg; radiation damping ~270 N s/m, carried by
  # the strips above (3 x 90 N s/m, as relative-velocity damping so the sea excites it too).
  - {type: hydrodynamics, name: added_mass_left, body: pontoon_left, added_mass: [[57.0]]}
  - {type: hydrodynamics, name: added_mass_right, body: pontoon_right, added_mass: [[57.0]]}
variants:
  optimum_damping:
    description: the damping optimum of section 4.1 for large heave (221 N s/m, zeta 0.45)
    set:
      elements.suspension_left.damping: 221.0
      elements.suspension_right.damping: 221.0
  rigid:
    description: no suspension, platform rigidly fixed to both pontoons (Tables 6-7 baseline)
    rigid_joins: [{body: pontoon_left, to: platform}, {body: pontoon_right, to: platform}]
    remove_elements: [suspension_left, suspension_right]
  driven_pontoons:
    description: pontoon heave prescribed (measured or reconstructed displacement in)
    drive_bodies: [pontoon_left, pontoon_right]
  # The articulated system of sections 2.2.2 and 3.1 (Figs. 3, 5). The base file above is the
  # lumped model of equation (1): both suspensions act on the platform itself, i.e. *without* the
  # spherical joint, and with no pitch. The two variants below share one layout (YAML anchor):
  # the platform gains pitch; its rear arch is rigid with it and hinged to each pontoon (pitch
  # free, translation shared: modelled as a stiff link, 200 kN/m, ~15 Hz, far above the 0.8 Hz
  # input and the 2-3 Hz suspension modes); its front rests on a front arch that carries the two
  # suspensions. 'articulated' puts the arch on a spherical joint (it rolls on its own);
  # 'arch_fixed' welds it to the platform, the paper's "without spherical joint" (Table 8).
  # Not in the paper, assumed: arch and hinge stations x = +-0.9 m, arch 5 kg (a 1.63 m tube
  # arch, roll inertia m W^2/12 = 1.1 kg m^2), platform pitch inertia 30 kg m^2 (Table 1 gives
  # roll only), pontoon pitch inertia m L^2/12 = 64 kg m^2 and pitch added mass a33 L_w^2/12.
  articulated: &arched_layout
    description: >-
      front arch on a spherical joint to the platform, suspensions under the arch ends, rear
      arch hinged to the pontoons (sections 2.2.2, 3.1; Table 8 "with spherical joint")
    add_bodies:
      front_arch: {mass: 5.0, inertia: {roll: 1.1}, cg: [0.9, 0.0, 0.45], dofs: [roll]}
    add_points:
      arch_left: {body: front_arch, at: [0.9, 0.815, 0.3]}
      arch_right: {body: front_arch, at: [0.9, -0.815, 0.3]}
      pontoon_left_front_top: {body: pontoon_left, at: [0.9, 0.815, 0.15]}
      pontoon_right_front_top: {body: pontoon_right, at: [0.9, -0.815, 0.15]}
      platform_rear_left: {body: platform, at: [-0.9, 0.815, 0.15]}
      platform_rear_right: {body: platform, at: [-0.9, -0.815, 0.15]}
      pontoon_left_rear_hinge: {body: pontoon_left, at: [-0.9, 0.815, 0.15]}
      pontoon_right_rear_hinge: {body: pontoon_right, at: [-0.9, -0.815, 0.15]}
    add_elements:
      - {type: suspension, name: rear_hinge_left, upper: platform_rear_left,
         lower: pontoon_left_rear_hinge, stiffness: 200000.0, damping: 600.0}
      - {type: suspension, name: rear_hinge_right, upper: platform_rear_right,
         lower: pontoon_right_rear_hinge, stiffness: 200000.0, damping: 600.0}
    spherical_joins: [{body: front_arch, to: platform, at: [0.9, 0.0, 0.45]}]
    set:
      bodies.platform.dofs: [heave, roll, pitch]
      bodies.platform.inertia: {roll: 22.25, pitch: 30.0}
      bodies.pontoon_left.dofs: [heave, pitch]
      bodies.pontoon_left.inertia: {pitch: 64.4}
      bodies.pontoon_right.dofs: [heave, pitch]
      bodies.pontoon_right.inertia: {pitch: 64.4}
      elements.added_mass_left.added_mass: [[57.0, 0.0], [0.0, 58.2]]
      elements.added_mass_right.added_mass: [[57.0, 0.0], [0.0, 58.2]]
      elements.suspension_left.upper: arch_left
      elements.suspension_left.lower: pontoon_left_front_top
      elements.suspension_right.upper: arch_right
      elements.suspension_right.lower: pontoon_right_front_top
  arch_fixed:
    <<: *arched_layout
    description: >-
      the articulated layout with the front arch welded to the platform (Table 8 "without
      spherical joint")
    spherical_joins: []
    rigid_joins: [{body: front_arch, to: platform}]
  # BEM pontoon coefficients (hull_geometry above, sealab_ros.hydro). The contact strips keep
  # their hydrostatic stiffness and lose their 90 N s/m: the BEM radiation damping replaces it,
  # on the absolute pontoon velocity (the sea then excites the pontoons through the strip
  # springs only; the cached diffraction forces are not an input of this model).
  bem_frequency:
    description: >-
      pontoon added mass and radiation damping of the BEM cache at 0.8 Hz
      (5.03 rad/s, the wave-impact frequency of section 4)
    set:
      elements.added_mass_left.added_mass: null
      elements.added_mass_left.coefficients: rescue_catamaran.hydro.npz
      elements.added_mass_left.frequency: 5.03
      elements.added_mass_right.added_mass: null
      elements.added_mass_right.coefficients: rescue_catamaran.hydro.npz
      elements.added_mass_right.frequency: 5.03
      elements.water_left_bow.damping: 0.0
      elements.water_left_mid.damping: 0.0
      elements.water_left_stern.damping: 0.0
      elements.water_right_bow.damping: 0.0
      elements.water_right_mid.damping: 0.0
      elements.water_right_stern.damping: 0.0
  bem_cummins:
    description: >-
      pontoon heave with A(inf) and the Cummins radiation memory fitted to
      the BEM cache (linear runs: sealab_ros.hydro.cummins)
    set:
      elements.added_mass_left.added_mass: null
      elements.added_mass_left.coefficients: rescue_catamaran.hydro.npz
      elements.added_mass_left.radiation: cummins
      elements.added_mass_right.added_mass: null
      elements.added_mass_right.coefficients: rescue_catamaran.hydro.npz
      elements.added_mass_right.radiation: cummins
      elements.water_left_bow.damping: 0.0
      elements.water_left_mid.damping: 0.0
      elements.water_left_stern.damping: 0.0
      elements.water_right_bow.damping: 0.0
      elements.water_right_mid.damping: 0.0
      elements.water_right_stern.damping: 0.0

