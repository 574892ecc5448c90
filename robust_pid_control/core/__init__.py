"""The math of the product, pure numpy and free of ROS.

model        M(q), C(q, q̇), G(q), the regressor Ψ and P (eqs. 1, 40–44)
laws         the paper's four laws and two classic references, behind a registry
reference    desired trajectories and the JointTrajectory-style sampled form
disturbance  u in eq. (1) and its bound (C2)
simulation   the shared stepping code: plant (RK4) and controller step, and the offline loop
metrics      per-joint error and torque measures
"""
