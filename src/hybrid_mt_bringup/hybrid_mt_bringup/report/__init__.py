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

# The names below are loaded on first use (PEP 562), not here: the ``report`` executable imports
# this package before cli.main can parse --help, and the modules pull in numpy, the simulator's
# numba kernels, matplotlib and rosbags (about 4 s).
_SOURCES = {
    "bag_typestore": "bags",
    "find_bags": "bags",
    "read_bag": "bags",
    "record_graph_runs": "bags",
    "build_report": "build",
    "check_claims": "claims",
    "main": "cli",
    "ReportError": "runs",
    "RunData": "runs",
    "RunSpec": "runs",
    "TuningSource": "runs",
    "load_tuning": "runs",
    "needed_runs": "runs",
    "run_metrics": "runs",
    "simulate_run": "runs",
}


def __getattr__(name: str):
    if name not in _SOURCES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{_SOURCES[name]}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted({*globals(), *_SOURCES})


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
