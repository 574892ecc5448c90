# Real time on a 2-core machine (docs/results.md §6): the paper arm at 2 kHz with a fixed command
# delay of 8 periods (4 ms). Measured idle, 2026-12-20: 13 of 13 runs of
#   experiment --law adaptive_pd_known --mode realtime --config config/realtime/paper_arm_2khz.yaml
# held 10 s (at most 1 late step in 20000; RMS error within 2 % of the undelayed lockstep run);
# the D arm_sim chooses itself from its warm-up (4 there) held 4 of 6. Twenty minutes later, the
# machine (a VM) answering twice as slowly, the same file held 0 of 8: exit 1 and one line each. The controller follows the
# D arm_sim announces. A URDF arm pays for every period of D in the controller's prediction (the
# UR5: use --control-rate 1000 and the chosen D).
/**/arm_sim:
  ros__parameters:
    command_delay_periods: 8
