"""Running the conformance checks: one driver session per clock mode (a fresh one for a check that
needs its own), one PASS/FAIL/SKIP line per check, the summary and the exit status."""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence, TextIO

from hybrid_mt_sim.conformance import (
    DOMAIN_LOCK,
    DriverSession,
    DriverSpec,
    Skip,
    lock_domain,
)
from hybrid_mt_sim.conformance_checks import (
    ON_EXIT,
    OWN_DRIVER,
    SHARED,
    Check,
    select_checks,
)
from hybrid_mt_sim.conformance_common import (
    CLOCK_MODES,
    EXIT_FAILED,
    EXIT_PASSED,
    UsageError,
)


@dataclass
class Result:
    check: Check
    status: str  # PASS, FAIL, SKIP
    reason: str = ""
    seconds: float = 0.0
    detail: str = ""  # the whole message and the driver's log tail (--verbose)


def one_line(error: BaseException) -> str:
    """The first non-empty line of an exception's message (its type for a non-assertion)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    text = lines[0] if lines else "(no message)"
    if not isinstance(error, AssertionError):
        text = f"{type(error).__name__}: {text}"
    return text if len(text) <= 400 else text[:397] + "..."


@dataclass
class Runner:
    spec: DriverSpec
    log_dir: Path
    domain_id: int | None = None
    verbose: bool = False
    out: TextIO = sys.stdout
    results: list[Result] = field(default_factory=list)
    _sessions: itertools.count = field(default_factory=itertools.count)

    def report(self, result: Result) -> None:
        self.results.append(result)
        line = f"{result.status} {result.check.label}"
        if result.reason:
            line += f": {result.reason}"
        print(f"{line} ({result.seconds:.1f} s)", file=self.out, flush=True)
        if self.verbose and result.status == "FAIL" and result.detail:
            for text in result.detail.rstrip().splitlines():
                print(f"    {text}", file=self.out)
            self.out.flush()

    def start(self, mode: str) -> DriverSession:
        log = self.log_dir / f"{self.spec.executable}_{mode}_{next(self._sessions)}.log"
        session = DriverSession(self.spec, mode, log, self.domain_id)
        print(
            f"  {mode} driver: ROS domain {session.domain_id}, log {log}",
            file=self.out,
            flush=True,
        )
        try:
            return session.start()
        except BaseException:
            session.stop()
            raise

    def attempt(self, check: Check, session: DriverSession) -> Result:
        t0 = time.monotonic()
        try:
            assert check.run is not None
            check.run(session)
        except Skip as skip:
            return Result(check, "SKIP", str(skip), time.monotonic() - t0)
        except Exception as error:
            detail = f"{error}\n--- driver log ({session.process.log_path}), end:\n"
            detail += session.process.log_tail()
            return Result(check, "FAIL", one_line(error), time.monotonic() - t0, detail)
        return Result(check, "PASS", "", time.monotonic() - t0)

    def run_mode(self, mode: str, checks: Sequence[Check]) -> None:
        shared = [c for c in checks if c.driver != OWN_DRIVER]
        if shared:
            self.run_shared(mode, shared)
        for check in checks:
            if check.driver == OWN_DRIVER:
                self.run_own(mode, check)

    def run_shared(self, mode: str, checks: Sequence[Check]) -> None:
        """The checks of one driver process, then its exit on SIGINT."""
        try:
            session = self.start(mode)
        except Exception as error:
            why_not = f"the driver did not start: {one_line(error)}"
            for check in checks:
                self.report(Result(check, "FAIL", why_not))
            return
        try:
            for check in checks:
                if check.driver == SHARED:
                    self.report(self.attempt(check, session))
        finally:
            t0 = time.monotonic()
            code = session.stop()
        for check in checks:
            if check.driver != ON_EXIT:
                continue
            if code == 0:
                self.report(Result(check, "PASS", "", time.monotonic() - t0))
            else:
                reason = f"exited with {code} on SIGINT (its log: {session.process.log_path})"
                self.report(Result(check, "FAIL", reason, 0.0, session.process.log_tail()))

    def run_own(self, mode: str, check: Check) -> None:
        """A check that needs a driver of its own, which must also exit cleanly after it."""
        try:
            session = self.start(mode)
        except Exception as error:
            self.report(Result(check, "FAIL", f"the driver did not start: {one_line(error)}"))
            return
        try:
            result = self.attempt(check, session)
        finally:
            code = session.stop()
        if code != 0 and result.status != "FAIL":
            result.status = "FAIL"
            result.reason = f"exited with {code} on SIGINT (its log: {session.process.log_path})"
        self.report(result)


def run_checks(
    spec: DriverSpec,
    checks: Sequence[Check],
    log_dir: Path,
    domain_id: int | None = None,
    verbose: bool = False,
    out: TextIO = sys.stdout,
) -> list[Result]:
    """Run ``checks`` (in :data:`CHECKS` order) on the driver; one line each on ``out``."""
    # Localhost discovery unless the user chose otherwise: the probe (rcl reads it at init) and
    # the driver (it inherits os.environ) must not reach out to, or hear, the network.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    log_dir.mkdir(parents=True, exist_ok=True)
    runner = Runner(spec, log_dir, domain_id, verbose, out)
    for mode in ("lockstep", "realtime"):
        of_mode = [c for c in checks if c.mode == mode]
        if of_mode:
            runner.run_mode(mode, of_mode)
    return runner.results


def summary(spec: DriverSpec, results: Sequence[Result], log_dir: Path) -> tuple[str, int]:
    """(summary line, exit status)."""
    counts = {s: sum(r.status == s for r in results) for s in ("PASS", "FAIL", "SKIP")}
    verdict = "FAILED" if counts["FAIL"] else "PASSED"
    line = (
        f"{verdict} {spec.label()}: {len(results)} checks, {counts['PASS']} passed, "
        f"{counts['FAIL']} failed, {counts['SKIP']} skipped (driver logs: {log_dir})"
    )
    return line, EXIT_FAILED if counts["FAIL"] else EXIT_PASSED


def run_from_arguments(args: argparse.Namespace, executable_path: Path) -> int:
    """The command line's run (hybrid_mt_sim.check_card_driver parsed ``args``)."""
    modes = CLOCK_MODES[args.clock_mode]
    checks = select_checks(modes, args.check)
    params = list(args.param)
    files = list(args.params_file)
    if args.machine_file:
        # As the launch file passes it: the file's parameters, then its path as machine_file.
        files.insert(0, args.machine_file)
        params.insert(0, ("machine_file", json.dumps(args.machine_file)))  # a YAML string
    spec = DriverSpec(
        args.package,
        args.executable,
        executable_path,
        params,
        files,
        args.node_name,
        args.expect_card_cycle_s,
        args.expect_start_mm,
        args.startup_timeout_s,
    )
    lock = None
    if args.domain is not None:
        lock = lock_domain(args.domain)
        if lock is None:
            raise UsageError(
                f"--domain {args.domain}: held by another check or graph test "
                f"({DOMAIN_LOCK.format(args.domain)})"
            )
    log_dir = Path(args.log_dir) if args.log_dir else Path(tempfile.mkdtemp(prefix="hmt-check-"))
    try:
        print(
            f"check_card_driver: {spec.label()} ({executable_path}), "
            f"{' and '.join(modes)}, {len(checks)} checks",
            flush=True,
        )
        results = run_checks(spec, checks, log_dir, args.domain, args.verbose)
    finally:
        if lock is not None:
            lock.close()
    line, code = summary(spec, results, log_dir)
    print(line, flush=True)
    return code
