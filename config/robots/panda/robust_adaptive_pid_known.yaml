# panda, controller: robust adaptive PID, known disturbance bound (eqs. 3, 7-10).
# Φ = 1 I: at 5 I and 2 kHz the adaptation loop diverges without the effort limits (it is held only by
# saturation); at 1 I it stays stable without them and tracks better (late RMS 0.018 vs 0.040 rad, known bound).
/**/controller:
  ros__parameters:
    law: robust_adaptive_pid_known
    kp: [600.0, 600.0, 200.0, 600.0, 50.0, 50.0, 10.0]
    kd: [60.0, 60.0, 20.0, 60.0, 3.0, 3.0, 1.0]
    ki: []  # [] = K_I = K_D, the condition (28) of the PID laws
    gamma: 5.0
    phi: [1.0]  # Φ = 1.0 I: one value for every parameter (barycentric or base)
    bound: [3.0, 1.0, 1.0, 1.0]
    lambda1: 40.0
    lambda2: 40.0
    p_hat0: []  # [] = P̂(0) = 0, whatever the number of parameters
    b_hat0: 0.0
    epsilon0: 1.0
