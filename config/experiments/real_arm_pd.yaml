# real_arm.yaml (trajectory 2 on the ur5_identified plant, nominal model from the same set
# scaled by up to 10 %) tracked by PD with gravity compensation, the PD baseline, with the
# gains re-derived for ur5_identified (see real_arm.yaml). Format: ur5_smfc.core.experiment.
name: real_arm_pd
dt_s: 0.001                        # controller, IK and plant period [s] (paper: 1 ms)

robot:
  parameter_set: ur5_identified    # ur5_cb3 DH, identified links, rotor inertia and friction

trajectory:
  kind: paper_2                    # x = 0.37 + r cos(1.26 t), y = 0.37 + r sin(1.26 t), z = 0.05 t
  radius_m: 0.1                    # rpy = (0.01, -1.0, -0.01) rad
  duration_s: 4.986655             # one revolution, 2 pi / 1.26 s (4987 steps)

controller:
  law: pd
  # tau = K_p e + K_d edot + G_n(q) (Table 3 baseline). K_d = real_arm.yaml's theta0 (re-derived
  # for ur5_identified), K_p = lambda K_d: the SMFC's linear part at lambda = 50.
  kp_nm_rad: [51250.0, 58750.0, 59500.0, 4300.0, 4025.0, 3975.0]     # K_p [N m/rad]
  kd_nm_s_rad: [1025.0, 1175.0, 1190.0, 86.0, 80.5, 79.5]             # K_d [N m s/rad]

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
