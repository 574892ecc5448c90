# two_link_paper, controller: classic reference: computed torque with the nominal (URDF) model (kp, kd act as 1/s², 1/s).
# The paper's gains, eq. (45).
/**/controller:
  ros__parameters:
    law: computed_torque
    kp: [1000.0, 400.0]
    kd: [180.0, 150.0]
    ki: []  # [] = K_I = K_D, the condition (28) of the PID laws
    gamma: 5.0
    phi: [5.0]  # Φ = 5.0 I: one value for every parameter (barycentric or base)
    bound: [2.0, 3.0, 6.0, 1.0]
    lambda1: 40.0
    lambda2: 40.0
    p_hat0: []  # [] = P̂(0) = 0, whatever the number of parameters
    b_hat0: 0.0
    epsilon0: 1.0
