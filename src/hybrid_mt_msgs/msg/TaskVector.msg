# Six task-space coordinates of the hybrid machine, in the paper's order
# (Chin & Chen 2007, Eq. 1-2): position of the platform centroid and its
# orientation angles of Eq. 2, expressed in the fixed base frame "hmt_base".
# The message that uses this type states whether it is a pose (mm, rad),
# a rate (mm/s, rad/s), an increment per control period (mm, rad) or a card
# command (command units per control period).
float64 x      # along base X
float64 y      # along base Y
float64 z      # along base Z (up)
float64 alpha  # rotation angle alpha of Eq. 2
float64 beta   # rotation angle beta of Eq. 2
float64 gamma  # rotation angle gamma of Eq. 2
