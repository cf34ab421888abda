# Trajectory 2 (r = 0.1 m, one revolution) as in default.yaml, tracked by the classical
# sliding mode controller with a boundary layer, the SMC baseline of Table 3. Everything but
# the controller is the default experiment's. Format: ur5_smfc.core.experiment; real
# numbers with a decimal point (these sections are also ROS 2 parameters).
name: smc
dt_s: 0.001                        # controller, IK and plant period [s] (paper: 1 ms)

robot:
  parameter_set: paper             # DH set of eq. (6); Kufieta Model C inertias
  armature_kgm2: 0.1               # rotor inertia of every joint [kg m^2] (0.0: rigid model)

trajectory:
  kind: paper_2                    # x = 0.37 + r cos(1.26 t), y = 0.37 + r sin(1.26 t), z = 0.05 t
  radius_m: 0.1                    # rpy = (0.01, -1.0, -0.01) rad
  duration_s: 4.986655             # one revolution, 2 pi / 1.26 s (4987 steps)

controller:
  law: smc
  # tau = M_n (qdd_d + lambda edot) + C_n qd + G_n + K sat(s / phi) + K_d s (Table 3 baseline).
  # K and K_d are the SMFC's initial psi0 and theta0, so that the two laws differ only in
  # structure (fixed gains, boundary layer instead of sign and fuzzy adaptation);
  # phi = K / K_d, so the gain inside the layer is 2 K_d: (K / phi + K_d) dt / m_i = 1.
  lambda: 50.0                     # [1/s], the same surface as the SMFC
  switching_gain_nm: [8.28, 6.325, 6.555, 0.805, 0.805, 0.7475]               # K [N m]
  boundary_layer_rad_s: [0.063692, 0.013316, 0.021145, 0.014037, 0.015654, 0.014929]  # phi [rad/s]
  linear_gain_nm_s_rad: [130.0, 475.0, 310.0, 57.35, 51.425, 50.069]          # K_d [N m s/rad]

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
