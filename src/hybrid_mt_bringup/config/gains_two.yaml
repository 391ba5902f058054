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
    - 2.830469923467563
    - 1.257153756288296
    - 0.0
    ke:
    - 0.0
    - 0.0
    - 0.0
    - 16.438595236392246
    - 192.7498748301266
    - 0.0
    kv:
    - 0.0
    - 0.0
    - 0.0
    - 152.79689101876355
    - 195.99551772643827
    - 0.0
