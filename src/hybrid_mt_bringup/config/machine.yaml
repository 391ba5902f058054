# The machine: periods, scales and limits. Geometry and plant models are the paper's
# (docs/kinematics.md, docs/plants-and-card.md); every node takes what it needs from here.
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
ccpm_controller:
  ros__parameters:
    scale_resolution_mm: 0.001
    curvature_term: false
ik_splitter:
  ros__parameters:
    max_leg_command: 300.0        # per-step speed limit of a leg: about 80 mm/s (gain 0.27 mm/s per unit)
    max_base_command: 600.0       # per-step speed limit of the base: about 100 mm/s (X 0.18, Y 0.17)
