# CCPM gains tuned by tune_offline on trajectory two, seed 6 (the best of seeds 1..8).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    control_level: CCPM
    kc:
    - 3.664382614500632
    - 4.264740242710345
    - 1.2337601029969243
    - 2.1958372076389385
    - 1.2580883580096798
    - 2.805917554776721
    ke:
    - 0.0
    - 0.0
    - 0.0
    - 23.80058651026393
    - 211.10278234747156
    - 0.0
    kv:
    - 0.0
    - 0.0
    - 0.0
    - 198.6782061369001
    - 181.447202155306
    - 0.0
