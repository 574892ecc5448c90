# three_link_planar: urdf/three_link_planar.urdf (uniform rods) with 20 % heavier links than its model.
# Plant: the URDF with every mass and inertia x 1.2 (plant.mass_scale; the controller's nominal model is
# the URDF as given); disturbance u = 1 + 2e + 5ė per joint (as the paper's; ‖c‖ = √3 <= b1 = 2).
# Reference q_d = offset + amplitude cos(πt) rad inside the +-170 deg limits; q(0) = q_d(0) − 0.2 rad.
# Use: simulate --robot three_link_planar --law LAW (this file + config/robots/three_link_planar/LAW.yaml),
#      or --params-file this file and the law's file for arm_sim, controller and trajectory.
/**/arm_sim:
  ros__parameters:
    robot: three_link_planar
    initial_position: [1.1, -0.1, 0.6]
    initial_velocity: [0.0, 0.0, 0.0]
    disturbance:
      type: paper
      constant: [1.0, 1.0, 1.0]
      error_gain: 2.0
      velocity_error_gain: 5.0
      amplitude: [1.0, 1.0, 1.0]
    payload:
      link: ""
      mass: 0.0
      com: [0.0, 0.0, 0.0]
    plant: {mass_scale: 1.2}
    control_period: 0.0005
    effort_limit: [300.0, 300.0, 300.0]
/**/controller:
  ros__parameters:
    robot: three_link_planar
    control_period: 0.0005
    effort_limit: [300.0, 300.0, 300.0]
/**/trajectory:
  ros__parameters:
    joint_names: ["joint1", "joint2", "joint3"]
    reference: {type: cosine}
    cosine:
      amplitude: [0.8, 0.6, 0.5]
      omega: [3.141592653589793, 3.141592653589793, 3.141592653589793]
      offset: [0.5, -0.5, 0.3]
      phase: [0.0, 0.0, 0.0]
    duration: 10.0
    sample_period: 0.001
