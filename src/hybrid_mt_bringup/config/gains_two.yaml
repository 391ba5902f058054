# Shipped default: the best of seeds 1..8 (seed 6) of 'tune_offline
# --paper-tables --seeds 8' (paper GA settings, Tables 2/4/6; every axis held; candidates
# also run under constant mu 0.5 and 0; docs/tuning.md, docs/results/). Re-tune with
# tune_offline or the tune_gains action; pass your file with gains_file:=... . No
# control_level here: the level is the launch argument control_level (US, CCS or CCPM,
# default CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 3.664382614500632
    - 4.264740242710345
    - 1.2337601029969243
    - 2.1958372076389385
    - 1.2580883580096798
    - 2.805917554776721
    ke:
    - 0.0
    - 0.0
    - 0.0
    - 23.80058651026393
    - 211.10278234747156
    - 0.0
    kv:
    - 0.0
    - 0.0
    - 0.0
    - 198.6782061369001
    - 181.447202155306
    - 0.0
