# Shipped default: the best of seeds 1..8 (seed 5) of 'tune_offline --paper-tables --seeds 8'
# (paper GA settings, Tables 2/4/6; every axis held; candidates also run under constant mu 0.5
# and 0 and with every command one simulation step late; docs/tuning.md, docs/results/). Re-tune
# with tune_offline or the tune_gains action; pass your file with gains_file:=... . No
# control_level here: the level is the launch argument control_level (US, CCS or CCPM, default
# CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 2.25429749898672
    - 3.8629950170469445
    - 0.8042963068926877
    - 2.2883866199365808
    - 1.7634408602150538
    - 2.575414252676251
    ke:
    - 0.0
    - 0.0
    - 0.0
    - 7.812888920678063
    - 149.46455904441743
    - 0.0
    kv:
    - 0.0
    - 0.0
    - 0.0
    - 195.2745392556565
    - 186.4654411940014
    - 0.0
