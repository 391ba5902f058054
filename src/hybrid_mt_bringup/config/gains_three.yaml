# Shipped default: the best of seeds 1..4 (seed 1) of
# 'tune_offline --trajectory three --seeds 4' (law profile tracking_p: Kc and Kp at US;
# every candidate certified stable, docs/stability.md; also run under constant mu 0.5 and 0 and
# with every command one simulation step late; docs/tuning.md, docs/results/). Check any
# gains file with check_gains; re-tune with tune_offline or the tune_gains action; pass your
# file with gains_file:=... . No control_level here: the level is the launch argument
# control_level (US, CCS or CCPM, default CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 0.1001311303435615
    - 0.15927616050354051
    - 0.2503778938082636
    - 0.49930524759793055
    - 0.37361848222587796
    - 0.8950890494242186
    ke:
    - 21.08003719333381
    - 0.33968957871396893
    - 27.01338483179553
    - 14.095548720883103
    - 2.1015950218153208
    - 0.0
    kv:
    - 91.17993467324703
    - 127.29847650382662
    - 276.1690866175524
    - 17.159478339651432
    - 24.243377917650143
    - 0.0
    kp:
    - 22.902710821829626
    - 18.744486565100257
    - 16.30509977827051
    - 29.80144481796724
    - 29.04333023388885
    - 23.99931335383735
