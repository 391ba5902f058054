# Shipped default: written by 'tune_offline --paper-tables --seed 1' (paper GA settings,
# Tables 2/4/6; search ranges of hybrid_mt_ga.tuning.DEFAULT_RANGES). Re-tune with tune_offline
# or the tune_gains action; pass your file with gains_file:=... . No control_level here: the
# level is the launch argument control_level (US, CCS or CCPM, default CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 0.0
    - 0.0
    - 0.0
    - 2.7991416922966885
    - 1.2513268006580358
    - 0.0
    ke:
    - 0.0
    - 0.0
    - 0.0
    - 33.54667048136757
    - 215.12710106573206
    - 0.0
    kv:
    - 0.0
    - 0.0
    - 0.0
    - 120.01239777793673
    - 234.85396848103377
    - 0.0
