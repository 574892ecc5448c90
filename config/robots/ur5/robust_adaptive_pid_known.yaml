# ur5, controller: robust adaptive PID, known disturbance bound (eqs. 3, 7-10).
# Φ = 1 I: at 5 I the wrist_3 torque sits at its 28 N·m limit 64 % of the time after 1 s (known bound).
/**/controller:
  ros__parameters:
    law: robust_adaptive_pid_known
    kp: [1000.0, 1000.0, 500.0, 100.0, 100.0, 20.0]
    kd: [100.0, 100.0, 50.0, 10.0, 10.0, 2.0]
    ki: []  # [] = K_I = K_D, the condition (28) of the PID laws
    gamma: 5.0
    phi: [1.0]  # Φ = 1.0 I: one value for every parameter (barycentric or base)
    bound: [3.0, 1.0, 1.0, 1.0]
    lambda1: 40.0
    lambda2: 40.0
    p_hat0: []  # [] = P̂(0) = 0, whatever the number of parameters
    b_hat0: 0.0
    epsilon0: 1.0
