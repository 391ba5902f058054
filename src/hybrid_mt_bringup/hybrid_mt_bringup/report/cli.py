"""`report`: the paper's tables, claims and figures, from bags of graph runs and/or the simulator.

    report --out out                          # bags in out/bags where present, simulator for the
    rest
    report --out out --simulate               # the in-process simulator only
    report --out out --from-bags-only         # recorded bags only (no simulator at all)
    report --out out --record-graph           # first record the missing graph runs into out/bags
    report --out out --bags DIR [DIR ...]     # bags from elsewhere (directories are searched)

Writes ``<out>/report/``: ``report.md`` (Tables 3, 5, 7 and 9, 10, 11 beside the paper's
published values; the paper's qualitative claims checked one by one with a verdict),
``report.json``
(every number of the tables, per trajectory, level and strategy) and ``figures/*.png`` (in the
manner of Figs. 12, 14, 16-26).

Runs: for each trajectory, US, CCS and CCPM without allocation (mu = (1, 1), strategy "fixed"),
and CCPM with the paper's online GA allocation ("ga") and with the exact optimum ("exact").
Gains: the offline-tuned gains of out/tuning/tuning_<trajectory>.json, else
docs/results/tuning_<trajectory>.json (``tune_offline --paper-tables``), else the shipped
config/gains_<trajectory>.yaml; the report never tunes. A bag carries the gains it ran with
(custom_data ``hmt.gains``), so a report from bags alone needs nothing else; the tuning's
evaluations and wall times are read from the tuning JSON when there is one.

A lockstep graph run equals the simulator (test/test_graph_lockstep.py), so a report from bags of
lockstep runs and one from the simulator with the same gains agree to round-off; every index here
is computed by the same function from the same per-sample series in both cases.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

# paper.py is plain data; the rest of the report (numpy, the simulator's numba kernels,
# matplotlib, rosbags) is imported after the arguments are parsed, so --help answers at once.
from hybrid_mt_bringup.report.paper import (
    DEFAULT_DURATION_S,
    LEVEL_ORDER,
    STRATEGY_ORDER,
    TRAJECTORIES,
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="report",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--out", type=Path, default=Path("out"), help="output root; the report goes to OUT/report"
    )
    parser.add_argument(
        "--bags",
        type=Path,
        nargs="+",
        help="bag directories or folders of bags (None: OUT/bags)",
    )
    source = parser.add_mutually_exclusive_group()
    source.add_argument(
        "--simulate", action="store_true", help="the in-process simulator only (ignore bags)"
    )
    source.add_argument(
        "--from-bags-only", action="store_true", help="recorded bags only (no simulator)"
    )
    parser.add_argument(
        "--record-graph",
        action="store_true",
        help="first run the lockstep graph with record:=true for every run without a bag",
    )
    parser.add_argument(
        "--force-record",
        action="store_true",
        help="with --record-graph: record again even if a bag exists",
    )
    parser.add_argument(
        "--trajectories",
        nargs="+",
        default=list(TRAJECTORIES),
        choices=TRAJECTORIES,
        help="paper trajectories to report",
    )
    parser.add_argument(
        "--levels",
        nargs="+",
        default=list(LEVEL_ORDER),
        choices=LEVEL_ORDER,
        help="control levels of the runs without allocation",
    )
    parser.add_argument(
        "--strategies",
        nargs="+",
        default=list(STRATEGY_ORDER),
        choices=STRATEGY_ORDER,
        help="allocation strategies of the CCPM runs",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=DEFAULT_DURATION_S,
        help="seconds of each paper trajectory (10: the paper's)",
    )
    parser.add_argument("--seed", type=int, default=1, help="seed of the online GA allocation")
    parser.add_argument(
        "--tuning-dir",
        type=Path,
        nargs="*",
        default=[],
        help="more folders with tuning_<trajectory>.json (after OUT/tuning)",
    )
    parser.add_argument(
        "--timeout", type=float, default=300.0, help="seconds per graph run (--record-graph)"
    )
    args = parser.parse_args(argv)
    if args.record_graph and args.simulate:
        parser.error("--record-graph records bags; it cannot go with --simulate")
    from hybrid_mt_bringup.report.build import build_report
    from hybrid_mt_bringup.report.runs import ReportError

    try:
        report = build_report(args)
    except ReportError as exc:
        print(f"report: error: {exc}", file=sys.stderr)
        return 1
    for warning in report["warnings"]:
        print(f"report: warning: {warning}", file=sys.stderr)
    counts = {}
    for c in report["claims"]:
        counts[c["verdict"]] = counts.get(c["verdict"], 0) + 1
    print(
        f"report: {len(report['runs'])} runs ({report['mode']}), {len(report['figures'])} "
        "figures, claims: " + ", ".join(f"{v} {k}" for k, v in counts.items())
    )
    print(f"report: wrote {Path(report['report_dir']) / 'report.md'} and report.json")
    return 0
