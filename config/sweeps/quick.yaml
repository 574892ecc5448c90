# A quick look (under a minute on 2 cores): the known-bound PID law against its PD baseline over
# disturbance size, with a random unmodelled payload and a random error in the nominal r1 (the
# adaptive laws use the nominal model for Ψ's structure only: g/r1), 2 s runs at 2 kHz.
#   sweep config/sweeps/quick.yaml --output runs/sweep-quick
name: quick
laws: [robust_adaptive_pid_known, adaptive_pd_known]
robot: paper_arm
duration: 2.0
transient: 1.0
control_rate_hz: 2000
seed: 1
samples: 20
chunk_size: 50
factors:
  disturbance_scale: {values: [0.5, 1, 2, 4, 8]}
  payload: {uniform: [0.0, 0.5]}
  nominal_error.r1: {uniform: [-0.2, 0.2]}
