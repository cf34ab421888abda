# Trajectory 2 (r = 0.1 m, one revolution) as in default.yaml, tracked by PD with gravity
# compensation, the PD baseline of Table 3. Everything but the controller is the default
# experiment's. Format: ur5_smfc.core.experiment; real numbers with a decimal point (these
# sections are also ROS 2 parameters).
name: pd
dt_s: 0.001                        # controller, IK and plant period [s] (paper: 1 ms)

robot:
  parameter_set: paper             # DH set of eq. (6); Kufieta Model C inertias
  armature_kgm2: 0.1               # rotor inertia of every joint [kg m^2] (0.0: rigid model)

trajectory:
  kind: paper_2                    # x = 0.37 + r cos(1.26 t), y = 0.37 + r sin(1.26 t), z = 0.05 t
  radius_m: 0.1                    # rpy = (0.01, -1.0, -0.01) rad
  duration_s: 4.986655             # one revolution, 2 pi / 1.26 s (4987 steps)

controller:
  law: pd
  # tau = K_p e + K_d edot + G_n(q) (Table 3 baseline, gravity compensation with the
  # perturbed model). K_d = the SMFC's theta0, K_p = lambda K_d: the SMFC's linear part at
  # lambda = 50, without its feedforward and switching.
  kp_nm_rad: [6500.0, 23750.0, 15500.0, 2867.5, 2571.25, 2503.45]     # K_p [N m/rad]
  kd_nm_s_rad: [130.0, 475.0, 310.0, 57.35, 51.425, 50.069]           # K_d [N m s/rad]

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
