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
    - 3.6114154924540447
    - 4.663605369191522
    - 1.513287080084877
    - 1.9329900102520088
    - 2.3132775433326183
    - 4.118188970746012
    ke:
    - 73.04627709033689
    - 46.26392961876833
    - 39.47586009584436
    - 159.62005579000072
    - 17.862527716186253
    - 0.0
    kv:
    - 233.88694180196933
    - 267.45630975371336
    - 22.137663018858927
    - 183.9000548363255
    - 199.75013709081372
    - 0.0
