# The default experiment for the real-time mode: everything as in default.yaml but the
# SMFC's linear gain theta, a quarter of the default's (theta0 = 0.125 m_i / dt instead of
# 0.5 m_i / dt, and its projection bound likewise).
#
# Why: in real time the loop's delay is not always zero. An answer that misses the next
# tick is applied a period late, and on this 2-core machine a tenth to a half of the
# periods are (rclpy's state-to-command round trip is 0.5-0.8 ms at p50). The default
# gains are close to dead-beat (0.5 m_i / dt): with a delay of two periods or more they
# limit-cycle between the torque limits until a joint trips its speed limit. Measured in
# process (a constant delay of d periods, the default experiment otherwise):
#   theta0 x 1:    d = 1 fine; d = 2: 2,615 saturated steps; d = 3: 4,515
#   theta0 x 0.5:  d = 2 fine; d = 3: 412 saturated steps
#   theta0 x 0.25: d = 0..5 never saturates (max speed 0.27 of the limit)
# The price, without delay (scripts/simulate.py): E_p 1.52e-4 m instead of 5.84e-5 m, still
# below the SMC's 3.4e-4 m and the PD's 6.7e-4 m. Format: ur5_smfc.core.experiment.
#
#   scripts/run_experiment.py --config config/experiments/realtime.yaml --mode realtime --out out/realtime

name: realtime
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
  # theta0 = 0.125 m_i / dt, m_i the smallest diagonal inertia of joint i (rotor included), a
  # quarter of default.yaml's, for a loop delay of up to several periods [N m s/rad]:
  theta0_nm_s_rad: [32.5, 118.75, 77.5, 14.3375, 12.85625, 12.51725]
  # Projection bounds of the adapted consequents (2 x the initial values):
  psi_max_nm: [16.56, 12.65, 13.11, 1.61, 1.61, 1.495]
  theta_max_nm_s_rad: [65.0, 237.5, 155.0, 28.675, 25.7125, 25.0345]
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
