# The robustness study of docs/robustness.md (issue 14): the four paper laws and the two classic
# references on the paper's 10 s experiment, over the control rate, the size of the paper's
# disturbance u = s([1, 1]ᵀ + 2e + 5ė), and a random relative error of every parameter of the
# nominal model (±50 %; the adaptive laws use the nominal model for the regressor's structure
# only, g/r1, the references for M̂, Ĉ, Ĝ). 240 scenarios, 11 M control steps.
# Random disturbances: config/sweeps/random_disturbance.yaml (docs/robustness.md).
#   sweep config/sweeps/paper_robustness.yaml --output runs/paper_robustness
name: paper_robustness
laws: [robust_adaptive_pid_known, adaptive_pd_known, robust_adaptive_pid_unknown, adaptive_pd_unknown,
       pd_gravity, computed_torque]
robot: paper_arm
duration: 10.0
transient: 1.0
seed: 2013
samples: 2
chunk_size: 10
factors:
  control_rate_hz: {values: [1500, 2000, 5000, 10000]}
  disturbance_scale: {values: [0.5, 1, 2, 4, 8]}
  nominal_error.r1: {uniform: [-0.5, 0.5]}
  nominal_error.r2: {uniform: [-0.5, 0.5]}
  nominal_error.m1: {uniform: [-0.5, 0.5]}
  nominal_error.m2: {uniform: [-0.5, 0.5]}
