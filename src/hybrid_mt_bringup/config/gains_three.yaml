# Shipped default: written by 'tune_offline --paper-tables --seed 1' (paper GA settings,
# Tables 2/4/6; search ranges of hybrid_mt_ga.tuning.DEFAULT_RANGES). Re-tune with tune_offline
# or the tune_gains action; pass your file with gains_file:=... . No control_level here: the
# level is the launch argument control_level (US, CCS or CCPM, default CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 10.638380659466419
    - 16.80047683761295
    - 1.035705600457764
    - 1.9265527024771714
    - 2.4701952650025034
    - 0.0
    ke:
    - 131.55310778914242
    - 1.7377869966382948
    - 31.89471425506044
    - 241.62391817466562
    - 18.75602603533367
    - 0.0
    kv:
    - 5.470281095772835
    - 510.33545526071094
    - 294.8916386524569
    - 254.72188446224638
    - 164.07791526595616
    - 0.0
