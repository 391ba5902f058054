# The machine: one description for every node and for the offline simulator
# (hybrid_mt_control.machine.MachineConfig reads it; docs/machine.md). Geometry and plant models
# are the paper's (docs/kinematics.md, docs/plants-and-card.md).
#
# It is a ROS 2 parameter file: the launch file passes it to every node (--params-file), and a
# node started without it takes the same values as its defaults. A node's limit parameters may be
# set tighter than this file, never looser: a looser value is refused when the node starts. To run
# a different machine, give its own file to every node (launch argument machine_file, node
# parameter machine_file): the limits are then that file's.
/**:
  ros__parameters:
    control_period_s: 0.02        # T: trajectory sampling and control period (Sec. 4.1)
pci8134_sim:
  ros__parameters:
    card_cycle_s: 0.05            # PCI-8134 pulse cycle (Sec. 4.1)
    scale_resolution_mm: 0.001    # optical scales, 1 um
    max_command: 1000.0           # the card's own limit on |command| per axis, card units
    base_travel_mm: 100.0         # soft limits: base travel either side of its start
    soft_limit_margin_mm: 0.5     # and how far inside the stroke ends / travel they act
    command_wait_s: 0.008         # realtime: compute window of a control instant, s
    command_timeout_s: 0.2        # realtime watchdog: zero command after this long without one, s
ccpm_controller:
  ros__parameters:
    scale_resolution_mm: 0.001
    curvature_term: false
    max_following_error_mm: 10.0  # HOLD when |P_f - P_a| exceeds this, mm
    max_following_error_rad: 0.1  # ... or the orientation error this, rad
    feedback_timeout_periods: 3   # realtime: HOLD after this many periods without a reading
    reference_timeout_periods: 3  # HOLD after this many periods whose reference sample is missing
ik_splitter:
  ros__parameters:
    max_leg_command: 300.0        # per-step speed limit of a leg: about 80 mm/s (gain 0.27 mm/s per unit)
    max_base_command: 600.0       # per-step speed limit of the base: about 100 mm/s (X 0.18, Y 0.17)
    allocation_input: command     # what mu is computed for: command (Sec. 4.3 step 5) or reference
    split: plant_normalised       # platform's x-y share: plant_normalised or literal (Eq. 24-26)
    platform_xy_band_mm: 10.0     # the allocation keeps the platform's x-y offset within this, mm
mu_allocator:
  ros__parameters:
    profile: recommended          # online GA: recommended (warm start, w 1000), paper (Table 8) or custom
# Not parameters of any node (no node has this name): what the machine is, read by
# MachineConfig for the kinematics and the simulator.
hybrid_mt_machine:
  ros__parameters:
    base_radius_mm: 150.0         # Sec. 4.1
    platform_radius_mm: 120.0
    joint_separation_deg: 18.0
    stroke_min_mm: 258.0          # leg stroke
    stroke_max_mm: 308.0
    max_condition_number: 20.0
    pairing: offset_60
    plants: paper                 # the identified axis models of Eq. 15-17
# Not a node either: what a part program (G-code) is placed at and planned within
# (hybrid_mt_control.feed_planning, docs/part-programs.md). The program's origin sits at the
# datum; the planned reference keeps every drive inside these limits at every sample. They are
# planning limits, inside what the splitter passes (max_leg_command: about 80 mm/s a leg,
# max_base_command: about 100 mm/s), so the controller keeps room for its corrections.
hybrid_mt_part_program:
  ros__parameters:
    datum_x_mm: 0.0
    datum_y_mm: 0.0
    datum_z_mm: 265.0             # mid-stroke height of the level, centred platform
    rapid_feed_mm_min: 600.0      # G0 traverse rate along x-y-z; a tilt-only G0 has the drives' limits
    leg_max_velocity_mm_s: 40.0
    leg_max_acceleration_mm_s2: 50.0
    leg_max_jerk_mm_s3: 500.0
    base_max_velocity_mm_s: 50.0
    base_max_acceleration_mm_s2: 50.0
    base_max_jerk_mm_s3: 500.0
