# Physically consistent adaptation (issue 24, docs/results.md §8): the four paper laws on the Panda
# with its unknown payload, P̂ adapted by the paper's gradient (10), projected, or bregman, each
# from the same real-body initial estimates (the URDF's P, perturbed by seeds 1-6: σ = 0.3) and
# payloads 1 and 3 kg on panda_hand: 4 laws × 3 adaptations × 2 payloads × 6 draws = 144 scenarios,
# 3 s each at 2 kHz. Study table: python bench/consistent_adaptation.py runs/consistent_panda
#   sweep config/sweeps/consistent_adaptation_panda.yaml --output runs/consistent_panda
name: consistent_adaptation_panda
laws: [robust_adaptive_pid_known, adaptive_pd_known, robust_adaptive_pid_unknown, adaptive_pd_unknown]
robot: panda
duration: 3.0
transient: 1.0
control_rate_hz: 2000
seed: 24
samples: 1
chunk_size: 6
factors:
  adaptation: {values: [gradient, projected, bregman]}
  payload: {values: [1.0, 3.0]}
  initial_estimate_error: {values: [0.3]}
  initial_estimate_seed: {values: [1, 2, 3, 4, 5, 6]}
