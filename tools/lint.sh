#!/usr/bin/env bash
# make lint: ruff (lint and format check) over the whole tree, mypy over the ROS-free core
# modules (the science and the policies). Settings: pyproject.toml. Zero findings or it fails.
set -euo pipefail
cd "$(dirname "$0")/.."
RUFF=.venv/bin/ruff
MYPY=.venv/bin/mypy
CORE=(
  src/hybrid_mt_control/hybrid_mt_control/{machine,parameter_choices,splitter_policy,supervisor,validation}.py
  src/hybrid_mt_control/hybrid_mt_control/input_gate.py
  src/hybrid_mt_control/hybrid_mt_control/gains.py
  src/hybrid_mt_bringup/hybrid_mt_bringup/stall_monitor.py
  src/hybrid_mt_bringup/hybrid_mt_bringup/{recording_policy,preflight,composed,scene}.py
  src/hybrid_mt_sim/hybrid_mt_sim/{check_card_driver,conformance_common}.py
  src/hybrid_mt_control/hybrid_mt_control/node_parameters.py
  src/hybrid_mt_control/hybrid_mt_control/{kinematics,contour,control_law,trajectories}.py
  src/hybrid_mt_control/hybrid_mt_control/{part_program,feed_planning,trajectory_loading}.py
  src/hybrid_mt_control/hybrid_mt_control/{stability,plant_models,long_paths}.py
  src/hybrid_mt_sim/hybrid_mt_sim/{card,plants,scales,driver_policy}.py
  src/hybrid_mt_ga/hybrid_mt_ga/{objective,allocation,closed_loop,gains_file,tuning}.py
  src/hybrid_mt_ga/hybrid_mt_ga/{machine_variants,seed_campaign}.py
  src/hybrid_mt_ga/hybrid_mt_ga/{engine,genome,operators}.py
)
"$RUFF" check --quiet .
"$RUFF" format --check --quiet .
# The packages' sources first, so a module is checked as the file in this tree.
MYPYPATH="src/hybrid_mt_control:src/hybrid_mt_sim:src/hybrid_mt_ga:src/hybrid_mt_bringup" \
  "$MYPY" --no-error-summary "${CORE[@]}"
echo "lint: ruff and mypy clean (${#CORE[@]} core modules typed)"
