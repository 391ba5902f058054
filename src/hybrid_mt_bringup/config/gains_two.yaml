# Shipped default: the best of seeds 1..4 (seed 4) of
# 'tune_offline --trajectory two --seeds 4' (law profile tracking_p: Kc and Kp at US;
# every candidate certified stable, docs/stability.md; also run under constant mu 0.5 and 0 and
# with every command one simulation step late; docs/tuning.md, docs/results/). Check any
# gains file with check_gains; re-tune with tune_offline or the tune_gains action; pass your
# file with gains_file:=... . No control_level here: the level is the launch argument
# control_level (US, CCS or CCPM, default CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 0.7914512552750161
    - 0.999426841189233
    - 0.4543709319791145
    - 0.40777531411677753
    - 0.40012016307846365
    - 0.8484247669456166
    ke:
    - 0.0
    - 0.0
    - 0.0
    - 18.108270748396635
    - 18.480547409579668
    - 0.0
    kv:
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    - 0.0
    kp:
    - 28.78437879979973
    - 15.218196123310207
    - 7.2388527287032405
    - 29.118260496387954
    - 28.334883055575425
    - 26.334682783777986
