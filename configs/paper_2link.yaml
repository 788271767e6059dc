# Table 1 of the seed paper ("On Orbit Servicing Flexible Space Robots Dynamics and Control
# During Capturing Target"), AS PRINTED: a rigid base and two flexible links, planar model.
# Every key carries its SI unit in its name. Load with load_config("paper_2link").
#
# What is physically odd in Table 1 (kept anyway, this config reproduces the paper; see
# three_link.yaml for a consistent robot):
#   * Base inertia: a uniform 10 kg, 1 m x 1 m x 1 m cube has Jzz = m (a^2 + b^2) / 12
#     = 10 * 2 / 12 = 1.667 kg m^2, about 110 times the printed 0.015 kg m^2.
#   * Base "density 3.6 kg/m": a per-length density means nothing for a rigid base (and
#     10 kg / 1 m^3 would be 10 kg/m^3); it is not used.
#   * Link J = 0.015 kg m^2 for the 1 kg tip body: a compact 1 kg steel body is ~5 cm across
#     (1 kg / 7850 kg/m^3 = 127 cm^3) with J ~ m a^2 / 6 ~ 4e-4 kg m^2, ~35 times less.
#   * Mass budget: 1 kg lumped at the tip of a 0.2 m link against 1.5 kg/m * 0.2 m = 0.3 kg
#     of beam, so the tip bodies dominate the arm's inertia.
#   * Young's modulus is printed as "210" with no unit; read as 210 GPa (steel).
name: paper_2link
description: >-
  Seed paper Table 1 as printed: 10 kg base with 1 m cube size and J = 0.015 kg m^2, two
  0.2 m steel links of 1.5 kg/m (E = 210 GPa) with 1 kg / 0.015 kg m^2 lumped at each tip.
  Physically odd values kept on purpose (see the comments in the file).

robot:
  # joint_armature_kgm2 is not in Table 1: the reflected rotor inertia of each joint motor,
  # J_rotor * N^2 = 1e-6 kg m^2 * 100^2 = 0.01 kg m^2 (a small servo behind a 100:1 gear).
  # Without it a joint torque meets ~1e-4 kg m^2 at high frequency (the slope mode of the
  # stiff 0.2 m rod), and no digital joint servo at 1 kHz is stable with a useful gain.
  base:
    mass_kg: 10.0
    inertia_kgm2: 0.015            # Table 1 Jzz, as printed (uniform cube would be 1.667)
    size_m: [1.0, 1.0, 1.0]        # Table 1 "Length 1,1,1": rendering/documentation only
    joint1_mount_m: [0.5, 0.0]     # centre of the +x face of the 1 m cube

  # Table 1 "Mass 1" of a link is read through eq. (3): m_i is lumped at x_i = L_i (the
  # actuator of the next joint, or the hand for the last link), on top of the distributed
  # 1.5 kg/m. Table 1 "J 0.015" of a link is read as the rotary inertia of that tip body.
  #
  # The paper gives no cross-section. Solid steel rod whose area matches 1.5 kg/m at the steel
  # density rho = 7850 kg/m^3:
  #   A = 1.5 / 7850 = 1.9108280e-4 m^2,  d = sqrt(4 A / pi) = sqrt(4 * 1.5 / (pi * 7850))
  #     = 0.015597890258706226 m (15.6 mm),
  #   I = pi d^4 / 64 = 2.9055834e-9 m^4  ->  EI = 610.17 N m^2, EA = 4.0127e7 N.
  # n_elements 1: one beam element per link = the paper's three nodal coordinates per link.
  links:
    - length_m: 0.2
      mass_per_length_kg_m: 1.5
      youngs_modulus_Pa: 210.0e9
      cross_section: {shape: solid_circle, diameter_m: 0.015597890258706226}
      tip_mass_kg: 1.0             # joint-2 actuator
      tip_inertia_kgm2: 0.015
      n_elements: 1
      joint_armature_kgm2: 0.01
    - length_m: 0.2
      mass_per_length_kg_m: 1.5
      youngs_modulus_Pa: 210.0e9
      cross_section: {shape: solid_circle, diameter_m: 0.015597890258706226}
      tip_mass_kg: 1.0             # hand
      tip_inertia_kgm2: 0.015
      n_elements: 1
      joint_armature_kgm2: 0.01

  geometric_stiffening: true
  stiffness_damping_s: 0.0         # the paper models no structural damping
  # Non-singular elbow (q2 != 0, pi) so the arm Jacobian is full rank at the start.
  initial_joint_angles_rad: [0.5, -1.0]

simulation:
  dt_s: 0.001
  t_final_s: 5.0
