# Output of the CCPM control law (Eq. 22-23) for the coming control period,
# published by ccpm_controller and consumed by ik_splitter.
# Frame: "hmt_base".
uint8 LEVEL_US=0     # conventional tracking: Kc only (Table 1)
uint8 LEVEL_CCS=1    # cross-coupled: Kc and Ke
uint8 LEVEL_CCPM=2   # cross-coupled pre-compensated: Kc, Ke and Kv

std_msgs/Header header
uint32 step_index                 # n of the feedback sample this command was computed from
uint8 control_level               # one of LEVEL_*
TaskVector delta_pose             # Dp(n+1) = (U_p(n+1), U_o(n+1)) in card command units per
                                  # control period (the plants' input units, Eq. 15-17)
TaskVector reference_increment    # planned tool increment P_f(n+1) - P_f(n), mm and rad (Eq. 8),
                                  # what the motion allocation (Eq. 14) minimises leg motion for
TaskVector platform_pose          # actual platform pose from forward kinematics, mm and rad
geometry_msgs/Vector3 position_contour_error     # E_r(n), mm, components along x, y, z
geometry_msgs/Vector3 orientation_contour_error  # E_or(n), rad, components along alpha, beta, gamma
