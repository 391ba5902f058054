# Shipped default: written by 'tune_offline --paper-tables --seed 1' (paper GA settings,
# Tables 2/4/6; search ranges of hybrid_mt_ga.tuning.DEFAULT_RANGES). Re-tune with tune_offline
# or the tune_gains action; pass your file with gains_file:=... . No control_level here: the
# level is the launch argument control_level (US, CCS or CCPM, default CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 6.246019598025892
    - 14.19202250673533
    - 0.7253796819493121
    - 0.0
    - 0.0
    - 0.0
    ke:
    - 98.59952793076317
    - 39.676417995851516
    - 111.24096988770474
    - 0.0
    - 0.0
    - 0.0
    kv:
    - 186.3147605083089
    - 234.88353241303673
    - 225.09119519347686
    - 0.0
    - 0.0
    - 0.0
