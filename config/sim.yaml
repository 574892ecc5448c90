# arm_sim: the paper's experiment (Xu & Qiao 2013, Sec. 4; NOTES.md).
# Plant r1 = 1 m, r2 = 0.8 m, m1 = m2 = 0.5 kg, g = 9.81 m/s² (g not printed in the paper);
# disturbance u = [1, 1]ᵀ + 2e + 5ė; q(0) = (0.6, 0.3) rad, q̇(0) = 0; 2 kHz lockstep.
# Use: ros2 run robust_pid_control arm_sim --ros-args --params-file config/sim.yaml
/**/arm_sim:
  ros__parameters:
    joint_names: [joint1, joint2]
    plant: {r1: 1.0, r2: 0.8, m1: 0.5, m2: 0.5, g: 9.81}
    initial_position: [0.6, 0.3]
    initial_velocity: [0.0, 0.0]
    disturbance:
      type: paper
      constant: [1.0, 1.0]
      error_gain: 2.0
      velocity_error_gain: 5.0
      amplitude: [1.0, 1.0]
      omega: 6.283185307179586
      hold: 0.0005
      seed: 0
    sensor_noise: {position_sigma: 0.0, velocity_sigma: 0.0, seed: 0}
    control_period: 0.0005
    rk4_substeps: 1
    effort_limit: [2000.0, 2000.0]
    mode: lockstep
    command_timeout: 0.01
    duration: 0.0
