# Result of tuning one control level (US, CCS or CCPM) on one trajectory or a family of them.
uint8 control_level            # MotionCommand.LEVEL_*
GainSet gains                  # all 24 gains after this level (zeros where the level has none)
float64 iae_position_mm        # mean |E_r|
float64 iae_orientation_rad    # mean |E_or|
float64 er_max_position_mm     # max |E_r|
float64 er_max_orientation_rad # max |E_or|
float64 best_cost              # the GA's cost for the best gains (see TuneGains.action; inf: uncertified, diverged or held)
uint32 evaluations             # closed-loop simulations run
float64 wall_time_s
string[] gains_on_bound        # names like "kc_x" of tuned gains that ended on a search bound
bool incumbent_kept            # the GA found nothing better than the gains before this level
uint32 diverged_generations    # generations in which every member diverged
float64 iae_orientation_ab_rad     # mean |E_or| of its alpha-beta part (the paper has no gamma gains)
float64 er_max_orientation_ab_rad  # max of the same
float64[] allocation_check         # constant mu every candidate also had to run under
float64 incumbent_cost             # the cost of those gains (inf: they diverge)
bool late_command_check            # every candidate also had to run with each command one sim step late
string certificate_refusal         # why these gains have no stability certificate ('' when proven)
float64 spectral_radius            # the worst spectral radius per period over the certificate's configurations
uint32 distinct_genomes            # distinct genomes the GA's cost ran (the rest of evaluations: its cache)
uint32 certified_genomes           # of those, how many the stability certificate accepted
float64 path_distance_max_mm       # the tool's largest distance to the path (of a family: the worst), mm
float64 peak_weight                # that peak's weight in the cost (0: IAE alone, the paper's cost)
bool usable                        # certified and finite best_cost: gains the controller can run
PathResult[] per_path              # a family: each path's figures (the fields above: the worst)
