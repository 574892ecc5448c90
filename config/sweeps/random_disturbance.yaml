# The robustness study's random-disturbance part (docs/robustness.md, issue 14): the four paper
# laws and the two references on the paper's 10 s experiment at 2 kHz, the paper's disturbance
# replaced by u uniform in ±s·[1, 1] N·m, redrawn every period (disturbance.type random, a new
# seed per scenario), s ∈ {1, 4, 8}: 6 laws × 3 scales × 10 seeds = 180 scenarios, 3.6 M steps.
#   sweep config/sweeps/random_disturbance.yaml --output runs/random_disturbance
name: random_disturbance
laws: [robust_adaptive_pid_known, adaptive_pd_known, robust_adaptive_pid_unknown, adaptive_pd_unknown,
       pd_gravity, computed_torque]
robot: paper_arm
duration: 10.0
transient: 1.0
seed: 2013
samples: 10
chunk_size: 30
factors:
  disturbance_type: {values: [random]}
  disturbance_scale: {values: [1, 4, 8]}
  disturbance_seed: {integers: [0, 1000000]}
