# One path's figures in a family's tuning (LevelResult.per_path): the level's best gains run on
# that path with mu = 1 (as LevelResult's own figures, which are the worst over the paths).
string trajectory                  # the path's name
float64 iae_position_mm            # mean |E_r|
float64 iae_orientation_rad        # mean |E_or|
float64 er_max_position_mm         # max |E_r|
float64 er_max_orientation_rad     # max |E_or|
float64 iae_orientation_ab_rad     # mean |E_or| of its alpha-beta part
float64 er_max_orientation_ab_rad  # max of the same
float64 path_distance_max_mm       # the tool's largest distance to the path, mm
float64 speed_mm_per_s             # its mean reference speed: its cost / this is its lag (s)
