# Health and tracking state of ccpm_controller, once per control period.
# Frame: "hmt_base"; tool pose = platform pose + base (x, y), Eq. 13.
uint8 MODE_IDLE=0      # waiting for the first reference and feedback
uint8 MODE_RUNNING=1   # tracking, motion commands published
uint8 MODE_HOLD=2      # holding: no motion commands, see hold_reason; leave by reset
uint8 MODE_FINISHED=3  # trajectory done

std_msgs/Header header
uint32 step_index
uint8 mode                           # one of MODE_*
string hold_reason                   # why the controller holds, empty otherwise
uint8 control_level                  # MotionCommand.LEVEL_*
TaskVector reference_pose            # mm, rad
TaskVector actual_pose               # tool pose from forward kinematics and base scales, mm, rad
TaskVector platform_pose             # platform pose from forward kinematics, mm, rad
float64 position_contour_error_mm        # |E_r(n)|
float64 orientation_contour_error_rad    # |E_or(n)|
float64 position_path_distance_mm        # true nearest distance to the planned path
float64 iae_position_mm                  # running IAE = mean |E_r| so far
float64 iae_orientation_rad              # running IAE = mean |E_or| so far
float64 er_max_position_mm               # running Er,max = max |E_r| so far
float64 er_max_orientation_rad           # running max |E_or| so far
uint32 fk_iterations                     # Newton iterations of the last forward kinematics
