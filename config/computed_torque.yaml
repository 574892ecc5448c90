# controller: classic reference: computed torque with the nominal model (kp, kd act as 1/s², 1/s).
# The paper's gains, eq. (45), and λ1 = λ2 = 40 (Sec. 4.2); P̂(0) = 0, b̂(0) = 0, ε(0) = 1 (not printed).
# Use: ros2 run robust_pid_control controller --ros-args --params-file config/computed_torque.yaml
/**/controller:
  ros__parameters:
    law: computed_torque
    kp: [1000.0, 400.0]
    kd: [180.0, 150.0]
    ki: []  # [] = K_I = K_D, the condition (28) of the PID laws
    gamma: 5.0
    phi: [5.0]  # Φ = 5 I: one value for every parameter (eq. 45's diag(5, 5, 5) here)
    bound: [2.0, 3.0, 6.0, 1.0]
    lambda1: 40.0
    lambda2: 40.0
    p_hat0: []  # [] = P̂(0) = 0, whatever the number of parameters
    b_hat0: 0.0
    epsilon0: 1.0
