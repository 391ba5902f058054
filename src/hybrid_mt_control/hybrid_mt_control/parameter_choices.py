"""The choices of the nodes' string parameters, for their tables and machine.yaml's checks
(imports nothing, so neither needs the code that owns them)."""

#: Choices owned by the code that uses them (control_law.LEVELS, allocation_split.SPLITS and
#: ALLOCATION_INPUTS, hybrid_mt_ga.allocation.STRATEGIES and PROFILES), repeated here so the help
#: need not import them; test_node_parameters checks they are the same.
CONTROL_LEVELS = ("US", "CCS", "CCPM")
SPLITS = ("plant_normalised", "literal")
ALLOCATION_INPUTS = ("command", "reference")
ALLOCATION_STRATEGIES = ("ga", "exact", "fixed")
ALLOCATION_PROFILES = ("recommended", "paper", "custom")
CLOCK_MODES = ("lockstep", "realtime")
