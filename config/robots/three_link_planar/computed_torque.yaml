# three_link_planar, controller: classic reference: computed torque with the nominal (URDF) model (kp, kd act as 1/s², 1/s).
/**/controller:
  ros__parameters:
    law: computed_torque
    kp: [2500.0, 2500.0, 2500.0]
    kd: [100.0, 100.0, 100.0]
    ki: []  # [] = K_I = K_D, the condition (28) of the PID laws
    gamma: 5.0
    phi: [5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0]  # one per barycentric parameter (10 per link)
    bound: [2.0, 3.0, 6.0, 1.0]
    lambda1: 40.0
    lambda2: 40.0
    p_hat0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    b_hat0: 0.0
    epsilon0: 1.0
