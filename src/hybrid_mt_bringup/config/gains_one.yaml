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
    - 4.215988365162244
    - 4.941677991559974
    - 1.3261903058913287
    - 2.387072932312901
    - 0.3789905347733829
    - 3.462828123882412
    ke:
    - 93.23252986195551
    - 15.200629425649096
    - 110.50253916028896
    - 0.0
    - 0.0
    - 0.0
    kv:
    - 211.09505757814176
    - 307.7862813818754
    - 209.5882507212169
    - 0.0
    - 0.0
    - 0.0
