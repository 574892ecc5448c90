# three_link_planar, controller: robust adaptive PID, unknown bound (eqs. 3, 10, 31-34).
# λ1 = 5 (the paper's 40 lets b̂ grow on the sampled chattering until the torque saturates at 300 N·m:
# late RMS error 0.17 rad measured at λ1 = 40, 0.004 rad at λ1 = 5).
/**/controller:
  ros__parameters:
    law: robust_adaptive_pid_unknown
    kp: [800.0, 400.0, 100.0]
    kd: [80.0, 40.0, 10.0]
    ki: []  # [] = K_I = K_D, the condition (28) of the PID laws
    gamma: 5.0
    phi: [5.0]  # Φ = 5.0 I: one value for every parameter (barycentric or base)
    bound: [2.0, 3.0, 6.0, 1.0]
    lambda1: 5.0
    lambda2: 40.0
    p_hat0: []  # [] = P̂(0) = 0, whatever the number of parameters
    b_hat0: 0.0
    epsilon0: 1.0
