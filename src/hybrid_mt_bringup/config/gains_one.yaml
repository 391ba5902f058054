# Shipped default: the best of seeds 1..4 (seed 2) of
# 'tune_offline --trajectory one --seeds 4' (law profile tracking_p: Kc and Kp at US;
# every candidate certified stable, docs/stability.md; also run under constant mu 0.5 and 0 and
# with every command one simulation step late; docs/tuning.md, docs/results/). Check any
# gains file with check_gains; re-tune with tune_offline or the tune_gains action; pass your
# file with gains_file:=... . No control_level here: the level is the launch argument
# control_level (US, CCS or CCPM, default CCPM).
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    kc:
    - 0.1027537372147915
    - 0.2582047063872398
    - 0.2340681400948907
    - 0.28176143814224064
    - 0.7659633311875641
    - 0.7841518250959636
    ke:
    - 21.218892306225115
    - 1.6847149703168587
    - 23.22698900889302
    - 0.0
    - 0.0
    - 0.0
    kv:
    - 33.792527954605056
    - 122.72560379562739
    - 40.54073385308633
    - 0.0
    - 0.0
    - 0.0
    kp:
    - 25.16455189185323
    - 17.070347853038648
    - 23.631414061941207
    - 3.6630570059366283
    - 3.2500107288462914
    - 16.062427580287533
