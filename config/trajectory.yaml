# trajectory: the paper's reference q1d = q2d = cos(πt), 10 s sampled every 1 ms.
# Use: ros2 run robust_pid_control trajectory --ros-args --params-file config/trajectory.yaml
/**/trajectory:
  ros__parameters:
    joint_names: [joint1, joint2]
    reference: {type: cosine}
    cosine:
      amplitude: [1.0, 1.0]
      omega: [3.141592653589793, 3.141592653589793]
      offset: [0.0, 0.0]
      phase: [0.0, 0.0]
    multisine:
      offset: [0.0, 0.0]
      amplitudes: [0.5, 0.3, 0.2]
      omegas: [1.0, 2.5, 4.0]
      phases: [0.0, 0.0, 0.0]
      joint_phase: 1.5707963267948966
    point_to_point:
      start: [0.6, 0.3]
      goal: [1.2, -0.4]
      move_duration: 2.0
      start_time: 0.5
    duration: 10.0
    sample_period: 0.001
