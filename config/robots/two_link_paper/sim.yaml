# two_link_paper: the paper's experiment (Sec. 4) on urdf/two_link_paper.urdf.
# The same plant, disturbance u = [1, 1] + 2e + 5ė, q(0), reference and gains (45) as config/sim.yaml
# and config/<law>.yaml; the URDF regressor adapts 10 barycentric parameters per link (20) where
# eq. (44) adapts 3, so phi and p_hat0 have 20 entries (Φ = 5 I, P̂(0) = 0).
# Use: simulate --robot two_link_paper --law LAW (this file + config/robots/two_link_paper/LAW.yaml),
#      or --params-file this file and the law's file for arm_sim, controller and trajectory.
/**/arm_sim:
  ros__parameters:
    robot: two_link_paper
    initial_position: [0.6, 0.3]
    initial_velocity: [0.0, 0.0]
    disturbance:
      type: paper
      constant: [1.0, 1.0]
      error_gain: 2.0
      velocity_error_gain: 5.0
      amplitude: [1.0, 1.0]
    payload:
      link: ""
      mass: 0.0
      com: [0.0, 0.0, 0.0]
    control_period: 0.0005
    effort_limit: [2000.0, 2000.0]
/**/controller:
  ros__parameters:
    robot: two_link_paper
    control_period: 0.0005
    effort_limit: [2000.0, 2000.0]
/**/trajectory:
  ros__parameters:
    joint_names: ["joint1", "joint2"]
    reference: {type: cosine}
    cosine:
      amplitude: [1.0, 1.0]
      omega: [3.141592653589793, 3.141592653589793]
      offset: [0.0, 0.0]
      phase: [0.0, 0.0]
    duration: 10.0
    sample_period: 0.001
