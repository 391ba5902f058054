# Commands for the eight drive axes for one control period, after the motion
# allocation (Eq. 24-25) and inverse kinematics (Eq. 26). Published by
# ik_splitter, consumed by the card driver (pci8134_sim or a real driver).
uint8 ALLOCATION_SERVICE=0    # mu from the allocation service
uint8 ALLOCATION_FALLBACK=1   # service missing or late: mu = (1, 1) used instead
uint8 ALLOCATION_IRRELEVANT=2 # step had no x-y part: mu irrelevant, (1, 1) used

std_msgs/Header header
uint32 step_index             # n of the motion command this was computed from
float64[6] leg_command        # leg_1..leg_6, card command units (input of Eq. 15)
float64[2] base_command       # base_x (Eq. 16), base_y (Eq. 17), card command units
float64 mu_x                  # share of the x command given to the XY base, 0..1 (Eq. 25)
float64 mu_y                  # share of the y command given to the XY base, 0..1
uint8 allocation_source       # one of ALLOCATION_*
bool stop                     # true: the splitter refused this period's command (a limit, see
                              # its /diagnostics); every axis is commanded zero
