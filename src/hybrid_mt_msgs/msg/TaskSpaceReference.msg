# One sample of the reference trajectory for the tool (Eq. 18-19), published
# by trajectory_generator once per control period (20 ms by default).
# Frame: "hmt_base" (fixed base frame). Tool pose = platform pose + base (x, y), Eq. 13.
std_msgs/Header header      # stamp: time of this sample (sim time in lockstep mode)
uint32 step_index           # n, 0 at the first sample of the trajectory
uint32 total_steps          # number of samples in the whole trajectory
string trajectory           # trajectory name, e.g. "one", "two", "three" or a custom name
TaskVector pose             # P_f(n), O_f(n): x, y, z in mm; alpha, beta, gamma in rad
TaskVector velocity         # V, omega: mm/s and rad/s
TaskVector acceleration     # mm/s^2 and rad/s^2 (for the contour error's curvature term)
TaskVector next_increment   # P_f(n+1) - P_f(n): mm and rad over the coming control period
bool final                  # true on the last sample of the trajectory
