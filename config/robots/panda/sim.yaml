# panda: Franka Emika Panda (example-robot-data panda.urdf, fingers locked) under a payload it does not know.
# Plant: the URDF plus a 1 kg point mass 10 cm out on panda_hand (the controller's nominal model is the
# URDF as given); disturbance u = 1 + 0.5e + 0.5ė per joint (the paper's form, gains scaled to these arms; ‖c‖ = √7, bound b = (3, 1, 1, 1) in the
# laws' bound). Reference q_d = offset + 0.4 cos(πt) rad, inside the joint limits (joint4 in
# [-3.07, -0.07], joint6 in [-0.02, 3.75]) and velocity limits (1.26 of 2.175 rad/s);
# q(0) = q_d(0) − 0.2 rad. Effort limits: the URDF's.
# Use: simulate --robot panda --law LAW (this file + config/robots/panda/LAW.yaml),
#      or --params-file this file and the law's file for arm_sim, controller and trajectory.
/**/arm_sim:
  ros__parameters:
    robot: panda
    initial_position: [0.2, 0.2, 0.2, -1.6, 0.2, 2.0, 1.0]
    initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    disturbance:
      type: paper
      constant: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      error_gain: 0.5
      velocity_error_gain: 0.5
      amplitude: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    payload:
      link: "panda_hand"
      mass: 1.0
      com: [0.0, 0.0, 0.1]
    control_period: 0.0005
    effort_limit: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
    # plant.engine: mujoco only (docs/mujoco.md): armature 0.1 kg·m² and damping 1 N·m·s/rad per joint as
    # MuJoCo Menagerie's panda.xml; Coulomb friction = half the range A/2 of the sigmoid friction identified by
    # Gaz et al., IEEE RA-L 2019 (its Coulomb level at speed), rounded to 0.01 N·m.
    mujoco:
      armature: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
      damping: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      frictionloss: [0.27, 0.44, 0.32, 0.64, 0.42, 0.15, 0.28]
    max_saturated_time: 0.5  # the start saturates a joint for up to 0.25 s (computed_torque), the default limit
/**/controller:
  ros__parameters:
    robot: panda
    control_period: 0.0005
    effort_limit: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
/**/trajectory:
  ros__parameters:
    joint_names: ["panda_joint1", "panda_joint2", "panda_joint3", "panda_joint4", "panda_joint5", "panda_joint6", "panda_joint7"]
    reference: {type: cosine}
    cosine:
      amplitude: [0.4, 0.4, 0.4, 0.4, 0.4, 0.4, 0.4]
      omega: [3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]
      offset: [0.0, 0.0, 0.0, -1.8, 0.0, 1.8, 0.8]
      phase: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    duration: 10.0
    sample_period: 0.001
