# CCPM gains tuned by tune_offline on family general (8 paths: one, two, three, pocket, helix, five_axis, lemniscate, rounded_square; the worst path's lag counts), seed 1 (the best of seeds 1..3), law profile tracking_p.
# Arrays ordered x, y, z, alpha, beta, gamma.
ccpm_controller:
  ros__parameters:
    control_level: CCPM
    kc:
    - 0.10679064444603391
    - 0.07111937629640226
    - 0.28709152897980594
    - 0.34473165963331187
    - 0.7334096273514055
    - 0.654531149417066
    ke:
    - 19.88995541568319
    - 0.9052598168943566
    - 16.53957036931073
    - 13.901039505996232
    - 10.203697875688434
    - 0.0
    kv:
    - 97.3521207352836
    - 195.55682712252343
    - 61.03807548339413
    - 297.6611115084758
    - 59.20511169921083
    - 0.0
    kp:
    - 28.04011158000143
    - 18.440588417614382
    - 27.676389385594735
    - 15.617137543809456
    - 20.198526571775982
    - 18.937386453043416
