# CCPM gains tuned by tune_offline on trajectory one, seed 1.
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    control_level: CCPM
    kc:
    - 8.538483179553204
    - 9.425029206303794
    - 1.0952483131869442
    - 0.0
    - 0.0
    - 0.0
    ke:
    - 75.03001692773526
    - 40.67081515389934
    - 131.10688315094293
    - 0.0
    - 0.0
    - 0.0
    kv:
    - 214.76098514650835
    - 292.91657725961426
    - 274.3962043726009
    - 0.0
    - 0.0
    - 0.0
