# The default experiment: the paper's trajectory 2 (eq. 47) with a radius of 0.1 m (the
# printed 1 m is out of the UR5's reach, see docs and reference/ur5-facts.md), one
# revolution (2 pi / 1.26 s), tracked by the sliding mode fuzzy controller (eq. 28, 44) on
# the UR5 plant with Kufieta's friction and a controller model perturbed by up to 10 %
# (uncertainty seed 0). Format: ur5_smfc.core.experiment.
#
# Every controller parameter is written out, the fuzzy partitions included. Real numbers
# carry a decimal point (8.0, not 8) and exponents a sign (1.0e-05): these sections are also
# ROS 2 parameters, whose arrays must be of one type, and YAML 1.1 reads "1e-5" as a string.
#
#   scripts/simulate.py --config config/experiments/default.yaml --out out/default
#   scripts/run_experiment.py --config config/experiments/default.yaml --out out/default_ros

name: default
dt_s: 0.001                        # controller, IK and plant period [s] (paper: 1 ms)

robot:
  parameter_set: paper             # DH set of eq. (6); Kufieta Model C inertias
  armature_kgm2: 0.1               # rotor inertia of every joint [kg m^2] (0.0: rigid model)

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
  # psi0 = 1.15 x the Coulomb friction (7.2, 5.5, 5.7, 0.7, 0.7, 0.65) N m [N m]:
  psi0_nm: [8.28, 6.325, 6.555, 0.805, 0.805, 0.7475]
  # theta0 = 0.5 m_i / dt, m_i the smallest diagonal inertia of joint i (rotor included) [N m s/rad]:
  theta0_nm_s_rad: [130.0, 475.0, 310.0, 57.35, 51.425, 50.069]
  # Projection bounds of the adapted consequents (2 x the initial values):
  psi_max_nm: [16.56, 12.65, 13.11, 1.61, 1.61, 1.495]
  theta_max_nm_s_rad: [260.0, 950.0, 620.0, 114.7, 102.85, 100.138]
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
  friction: kufieta                # dead zone 0.02 rad/s, F (sign(v) + v); the controller never sees it
  substeps: 1
  integrator: rk4

ik:
  solver: ekf                      # eq. (9)-(12) with covariance resetting
  seed_rad: [0.0, -1.5707963267948966, 0.0, -1.5707963267948966, 0.0, 0.0]   # home pose, first solve
  max_iterations: 200              # per step (paper: 200)
