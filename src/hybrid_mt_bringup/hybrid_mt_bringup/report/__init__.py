"""The report: the paper's tables, claims and figures, from bags of graph runs and/or the
simulator.

``python -m hybrid_mt_bringup.report --help`` (cli.py) for its use. The modules, one concern each:

    paper.py     the runs the report makes and the paper's published values
    runs.py      a run (RunSpec, RunData), its gains, the simulator run, run_metrics
    bags.py      reading runs from rosbag2 bags; recording the graph runs into bags
    claims.py    the paper's claims, one function each, with a verdict
    figures.py   the figures (Figs. 12, 14, 16-26)
    markdown.py  report.md
    build.py     build_report: everything above, into report.json and report.md
    cli.py       the command line (main)
"""

from hybrid_mt_bringup.report.bags import bag_typestore, find_bags, read_bag, record_graph_runs
from hybrid_mt_bringup.report.build import build_report
from hybrid_mt_bringup.report.claims import check_claims
from hybrid_mt_bringup.report.cli import main
from hybrid_mt_bringup.report.runs import (
    ReportError,
    RunData,
    RunSpec,
    TuningSource,
    load_tuning,
    needed_runs,
    run_metrics,
    simulate_run,
)

__all__ = [
    "ReportError",
    "RunData",
    "RunSpec",
    "TuningSource",
    "bag_typestore",
    "build_report",
    "check_claims",
    "find_bags",
    "load_tuning",
    "main",
    "needed_runs",
    "read_bag",
    "record_graph_runs",
    "run_metrics",
    "simulate_run",
]
