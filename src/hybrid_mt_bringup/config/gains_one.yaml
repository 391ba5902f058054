# Shipped default: the best of seeds 1..8 (seed 8) of 'tune_offline --paper-tables --seeds 8'
# (paper GA settings, Tables 2/4/6; every axis held; candidates also run under constant mu 0.5
# and 0 and with every command one simulation step late; docs/tuning.md, docs/results/). Re-tune
# with tune_offline or the tune_gains action; pass your file with gains_file:=... . No
# control_level here: the level is the launch argument control_level (US, CCS or CCPM, default
# CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 3.276026989008893
    - 4.8891686336218205
    - 1.3249171494647498
    - 0.39158381613141646
    - 1.77212407314689
    - 0.07226474024271035
    ke:
    - 111.93963235820041
    - 25.525784993920322
    - 82.59609469994993
    - 0.0
    - 0.0
    - 0.0
    kv:
    - 206.06537443673557
    - 331.46412989056574
    - 207.68376129509096
    - 0.0
    - 0.0
    - 0.0
