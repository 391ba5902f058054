# CCPM gains tuned by tune_offline on trajectory one, seed 8 (the best of seeds 1..8).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    control_level: CCPM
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
