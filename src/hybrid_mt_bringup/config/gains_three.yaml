# Shipped default: the best of seeds 1..8 (seed 8) of 'tune_offline
# --paper-tables --seeds 8' (paper GA settings, Tables 2/4/6; every axis held; candidates
# also run under constant mu 0.5 and 0; docs/tuning.md, docs/results/). Re-tune with
# tune_offline or the tune_gains action; pass your file with gains_file:=... . No
# control_level here: the level is the launch argument control_level (US, CCS or CCPM,
# default CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 4.1477242924921915
    - 4.87440574112486
    - 1.4365972867939822
    - 2.3883079417304436
    - 2.4230264883293993
    - 4.948368023269675
    ke:
    - 83.64666332880337
    - 22.582361776696946
    - 36.85487447249839
    - 211.85780702381803
    - 16.05779271868965
    - 0.0
    kv:
    - 280.6132131702549
    - 282.9563932002956
    - 203.83568175857712
    - 252.5331998188017
    - 156.04034046205564
    - 0.0
