# ur5: Universal Robots UR5 (example-robot-data ur5_robot.urdf) under a payload it does not know.
# Plant: the URDF plus a 2 kg point mass 5 cm out on tool0 (the controller's nominal model is the URDF
# as given, so P̂ has a real error to adapt to); disturbance u = 1 + 0.5e + 0.5ė per joint (the paper's form, gains scaled to these arms:
# ‖c‖ = √6, bound b = (3, 1, 1, 1)). Reference q_d = offset + 0.5 cos(πt) rad, inside the joint
# limits and velocity limits (1.57 of 3.15 rad/s); q(0) = q_d(0) − 0.2 rad. Effort limits: the URDF's.
# Use: simulate --robot ur5 --law LAW (this file + config/robots/ur5/LAW.yaml),
#      or --params-file this file and the law's file for arm_sim, controller and trajectory.
/**/arm_sim:
  ros__parameters:
    robot: ur5
    initial_position: [0.3, -0.9, 1.7, -1.3, -1.27, 0.3]
    initial_velocity: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    disturbance:
      type: paper
      constant: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      error_gain: 0.5
      velocity_error_gain: 0.5
      amplitude: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    payload:
      link: "tool0"
      mass: 2.0
      com: [0.0, 0.0, 0.05]
    control_period: 0.0005
    effort_limit: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
    # plant.engine: mujoco only (docs/mujoco.md): armature 0.1 kg·m² per joint as MuJoCo Menagerie's UR5e;
    # damping and Coulomb friction chosen, not identified — 1 N·m·s/rad (the Panda's Menagerie value) and
    # 2 % of each joint's effort limit. Menagerie's UR5e damping (200 / 15) belongs to its position servos.
    mujoco:
      armature: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
      damping: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      frictionloss: [3.0, 3.0, 3.0, 0.56, 0.56, 0.56]
    max_saturated_time: 0.5  # the start saturates a joint for up to 0.25 s (computed_torque), the default limit
/**/controller:
  ros__parameters:
    robot: ur5
    control_period: 0.0005
    effort_limit: [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
/**/trajectory:
  ros__parameters:
    joint_names: ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
    reference: {type: cosine}
    cosine:
      amplitude: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
      omega: [3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793, 3.141592653589793]
      offset: [0.0, -1.2, 1.4, -1.6, -1.57, 0.0]
      phase: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    duration: 10.0
    sample_period: 0.001
