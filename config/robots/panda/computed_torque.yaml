# panda, controller: classic reference: computed torque with the nominal (URDF) model (kp, kd act as 1/s², 1/s).
# kp = 2500, kd = 100 (the UR5s) diverge here once the start saturates the wrists.
/**/controller:
  ros__parameters:
    law: computed_torque
    kp: [900.0, 900.0, 900.0, 900.0, 900.0, 900.0, 900.0]
    kd: [60.0, 60.0, 60.0, 60.0, 60.0, 60.0, 60.0]
    ki: []  # [] = K_I = K_D, the condition (28) of the PID laws
    gamma: 5.0
    phi: [5.0]  # Φ = 5.0 I: one value for every parameter (barycentric or base)
    bound: [3.0, 1.0, 1.0, 1.0]
    lambda1: 40.0
    lambda2: 40.0
    p_hat0: []  # [] = P̂(0) = 0, whatever the number of parameters
    b_hat0: 0.0
    epsilon0: 1.0
