# CCPM gains tuned by tune_offline on trajectory two, seed 1.
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    control_level: CCPM
    kc:
    - 0.0
    - 0.0
    - 0.0
    - 1.8520849724626278
    - 1.359330519991417
    - 0.0
    ke:
    - 0.0
    - 0.0
    - 0.0
    - 30.504827980831127
    - 199.714469637365
    - 0.0
    kv:
    - 0.0
    - 0.0
    - 0.0
    - 172.0487328040436
    - 204.48227356173854
    - 0.0
