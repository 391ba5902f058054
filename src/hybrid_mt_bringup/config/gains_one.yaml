# Shipped default: written by 'tune_offline --paper-tables --seed 1' (paper GA settings,
# Tables 2/4/6; search ranges of hybrid_mt_ga.tuning.DEFAULT_RANGES). Re-tune with tune_offline
# or the tune_gains action; pass your file with gains_file:=... . No control_level here: the
# level is the launch argument control_level (US, CCS or CCPM, default CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 6.422125265240922
    - 16.758400686646162
    - 0.7483298762606394
    - 0.0
    - 0.0
    - 0.0
    ke:
    - 109.19648093841643
    - 23.277877118947142
    - 111.65839353408197
    - 0.0
    - 0.0
    - 0.0
    kv:
    - 193.8211382113821
    - 197.79128817681138
    - 210.55337004982954
    - 0.0
    - 0.0
    - 0.0
