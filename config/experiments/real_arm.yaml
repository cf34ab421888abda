# Trajectory 2 (r = 0.1 m, one revolution, as default.yaml) on a simulated UR5 that weighs
# what the real one weighs: the plant is the parameter set ur5_identified (ur5_cb3
# kinematics; the links, the rotor inertias 1.72, 1.56, 1.92, 0.160, 0.160, 0.160 kg m^2
# and the joint friction identified from the recorded arm; core.robot,
# docs/identification.md), and the controller's nominal model is the same set with the
# paper's protocol: every element of M, C qd and G scaled by a factor drawn in [0.9, 1.1].
# The SMFC here; real_arm_smc.yaml and real_arm_pd.yaml hold the baselines' gains.
#
# Gains re-derived for this set by the rules of default.yaml (ur5_smfc.core.control):
# theta0 = 0.5 m_min / dt with m_min the smallest diagonal of M(q) of ur5_identified over
# the joint space (20000 uniform configurations, rotor inertia included, rounded down):
# (2.05, 2.35, 2.38, 0.172, 0.161, 0.159) kg m^2 instead of (0.26, 0.95, 0.62, 0.1147,
# 0.10285, 0.100138); psi0 = 1.15 x the plant's Coulomb friction, now the identified
# (6.19, 7.578, 6.496, 1.597) N m on joints 1 to 4 (joints 5 and 6 keep Kufieta's 0.7 and
# 0.65, so their psi0 is unchanged). Changed: theta0, theta_max (all joints), psi0, psi_max
# (joints 1 to 4). Unchanged: lambda, rho, gamma, delta, the fuzzy partitions, switching,
# feedforward. scripts/identify_dynamics.py prints them (report.md, "gains"; psi0 from the
# unrounded fit, the same to 3 digits).
# Format: ur5_smfc.core.experiment.
#
#   scripts/simulate.py --config config/experiments/real_arm.yaml --out out/real_arm
#   scripts/reproduce_table3.py --out out/real_arm --no-trajectory1 \
#       --trajectory2 config/experiments/real_arm.yaml --smfc config/experiments/real_arm.yaml \
#       --smc config/experiments/real_arm_smc.yaml --pd config/experiments/real_arm_pd.yaml

name: real_arm
dt_s: 0.001                        # controller, IK and plant period [s] (paper: 1 ms)

robot:
  parameter_set: ur5_identified    # ur5_cb3 DH, identified links, rotor inertia and friction
  # armature_kgm2 not given: the set's own, identified rotor inertias

trajectory:
  kind: paper_2                    # x = 0.37 + r cos(1.26 t), y = 0.37 + r sin(1.26 t), z = 0.05 t
  radius_m: 0.1                    # rpy = (0.01, -1.0, -0.01) rad
  duration_s: 4.986655             # one revolution, 2 pi / 1.26 s (4987 steps)

controller:
  law: smfc
  # Table 2 of the paper.
  lambda: 50.0                     # sliding surface s = edot + lambda e [1/s] (eq. 20, 45)
  rho: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]       # adaptation rate of psi (eq. 44)
  gamma: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]     # adaptation rate of theta (eq. 44)
  delta: 0.01                      # delta-modification (eq. 44, Remark 3)
  # Initial consequents (not in the paper; ur5_smfc.core.control documents the choice).
  # Every rule of joint i starts at the same value, so the fuzzy outputs start at exactly
  # these gains; eq. (44) adapts each rule from there.
  # psi0 = 1.15 x the Coulomb friction of ur5_identified (6.19, 7.578, 6.496, 1.597, 0.7,
  # 0.65) N m [N m]:
  psi0_nm: [7.1185, 8.7147, 7.4704, 1.83655, 0.805, 0.7475]
  # theta0 = 0.5 m_i / dt, m_i the smallest diagonal inertia of joint i of ur5_identified
  # (rotor included) [N m s/rad]:
  theta0_nm_s_rad: [1025.0, 1175.0, 1190.0, 86.0, 80.5, 79.5]
  # Projection bounds of the adapted consequents (2 x the initial values):
  psi_max_nm: [14.237, 17.4294, 14.9408, 3.6731, 1.61, 1.495]
  theta_max_nm_s_rad: [2050.0, 2350.0, 2380.0, 172.0, 161.0, 159.0]
  switching: sign                  # sgn(s) as in eq. (28) ("saturation": sat(s / phi))
  boundary_layer_rad_s: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01]   # phi, used with "saturation" only
  feedforward: sliding             # M_n (qdd_d + lambda edot) + C_n qd + G_n ("paper": M_n qdd_d)
  # Fuzzy systems of eq. (13)-(18), the same partition for both and for every joint:
  # 9 Gaussian sets on e and 9 on edot, their full grid = 81 rules (rule j = 9 a + b: set a
  # of e, set b of edot). Centres log-spaced and symmetric (0, +-1e-5 ... +-1e-2 rad on e;
  # lambda times these on edot, where the sliding surface edot = -lambda e runs); widths
  # sigma = 0.4 |centre|, the zero set sigma = 0.5 x the smallest centre.
  fuzzy_switching:
    kind: explicit
    e_centres_rad: [-0.01, -0.001, -0.0001, -1.0e-05, 0.0, 1.0e-05, 0.0001, 0.001, 0.01]
    e_widths_rad: [0.004, 0.0004, 4.0e-05, 4.0e-06, 5.0e-06, 4.0e-06, 4.0e-05, 0.0004, 0.004]
    edot_centres_rad_s: [-0.5, -0.05, -0.005, -0.0005, 0.0, 0.0005, 0.005, 0.05, 0.5]
    edot_widths_rad_s: [0.2, 0.02, 0.002, 0.0002, 0.00025, 0.0002, 0.002, 0.02, 0.2]
  fuzzy_linear:
    kind: explicit
    e_centres_rad: [-0.01, -0.001, -0.0001, -1.0e-05, 0.0, 1.0e-05, 0.0001, 0.001, 0.01]
    e_widths_rad: [0.004, 0.0004, 4.0e-05, 4.0e-06, 5.0e-06, 4.0e-06, 4.0e-05, 0.0004, 0.004]
    edot_centres_rad_s: [-0.5, -0.05, -0.005, -0.0005, 0.0, 0.0005, 0.005, 0.05, 0.5]
    edot_widths_rad_s: [0.2, 0.02, 0.002, 0.0002, 0.00025, 0.0002, 0.002, 0.02, 0.2]

uncertainty:
  seed: 0                          # draws the scale factors of M_n, C_n qd, G_n once
  max_relative_error: 0.1          # every element scaled by a factor in [0.9, 1.1]

plant:
  friction: kufieta                # dead zone 0.02 rad/s, F_c sign(v) + F_v v_dz, the set's identified F; never seen by the controller
  substeps: 1
  integrator: rk4

ik:
  solver: ekf                      # eq. (9)-(12) with covariance resetting
  seed_rad: [0.0, -1.5707963267948966, 0.0, -1.5707963267948966, 0.0, 0.0]   # home pose, first solve
  max_iterations: 200              # per step (paper: 200)
