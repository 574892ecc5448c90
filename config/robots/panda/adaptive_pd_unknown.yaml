# panda, controller: adaptive PD baseline [26], unknown bound.
# Φ = 1 I; λ1 = 1: at the paper's 40 b̂ grows on the sampled chattering until a joint sits at its
# effort limit ~95 % of the time after 1 s; at 1 none (measured over 10 s).
/**/controller:
  ros__parameters:
    law: adaptive_pd_unknown
    kp: [600.0, 600.0, 200.0, 600.0, 50.0, 50.0, 10.0]
    kd: [60.0, 60.0, 20.0, 60.0, 3.0, 3.0, 1.0]
    ki: []  # [] = K_I = K_D, the condition (28) of the PID laws
    gamma: 5.0
    phi: [1.0]  # Φ = 1.0 I: one value for every parameter (barycentric or base)
    bound: [3.0, 1.0, 1.0, 1.0]
    lambda1: 1.0
    lambda2: 40.0
    p_hat0: []  # [] = P̂(0) = 0, whatever the number of parameters
    b_hat0: 0.0
    epsilon0: 1.0
