# Shipped default: written by 'tune_offline --paper-tables --seed 1' (paper GA settings,
# Tables 2/4/6; search ranges of hybrid_mt_ga.tuning.DEFAULT_RANGES). Re-tune with tune_offline
# or the tune_gains action; pass your file with gains_file:=... . No control_level here: the
# level is the launch argument control_level (US, CCS or CCPM, default CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 9.749803304484658
    - 19.9069403714565
    - 1.3409293565076412
    - 1.970636339794483
    - 2.4367212645733494
    - 0.0
    ke:
    - 131.55310778914242
    - 1.7377869966382948
    - 31.89471425506044
    - 241.62391817466562
    - 18.75602603533367
    - 0.0
    kv:
    - 206.74725222325537
    - 585.5289321221658
    - 61.459599933242735
    - 124.11606227499225
    - 257.33018620508784
    - 0.0
