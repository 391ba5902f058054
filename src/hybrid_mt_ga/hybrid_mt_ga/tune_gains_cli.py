"""`ros2 run hybrid_mt_ga tune_gains`: tune the CCPM gains through the gain_tuner action server.

Examples:
    tune_gains --trajectory three --seed 1
    tune_gains --trajectory my_path.csv --level CCS --population 20 --generations 30
    tune_gains --trajectory three --law paper   # the paper's law: Kc alone at US, Kp = 0
    tune_gains --trajectory one two my_part.ngc --name shop   # one gains set over them all
    tune_gains --trajectory three --fixed-gains gains_three.yaml   # its US held, from CCS on

The goal is validated here first, with the function the server uses (a rejected action goal
carries no reason): an invalid goal prints the reason and exits 2 without contacting the server.
A zero option (the default of the GA options) means the paper's default. Progress is shown from
the feedback, one line per generation (a rewritten line on a terminal). Ctrl-C cancels the
goal; the server then returns the best gains so far, which are still written if usable (a
second Ctrl-C stops waiting). Writes, under --output-dir (default out/tuning), the same files
as tune_offline:
    gains_<name>.yaml   ROS parameter file for ccpm_controller (``ros__parameters``)
    tuning_<name>.json  gains, IAE and Er,max per level (of a family: each path's and the
                        worst), evaluations, wall time, seed
(<name>: the trajectory's, or --name; a family's default: the names joined by '+'.) Gains are
written only when usable, as by tune_offline: otherwise one line says which level found nothing
and why, nothing is written and the exit status is 1 (--force writes the levels before it).
Exit status: 0 tuned (or --force wrote a partial result), 1 cancelled, aborted or nothing
usable, 2 invalid goal, no server within --timeout, or goal rejected by the server.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from diagnostic_msgs.msg import DiagnosticArray

    from hybrid_mt_ga.tuning import TuningOutcome
    from hybrid_mt_ga.tuning_goal import GainArrays, GoalFields, TuningJob
    from hybrid_mt_msgs.action import TuneGains

# rclpy, the messages and the model (numba kernels) are imported where they are used, after
# the arguments are parsed: --help answers at once instead of after about 4 s of imports.

EXIT_OK, EXIT_STOPPED, EXIT_INVALID = 0, 1, 2
#: tuning_goal.LEVEL_ALL (TuneGains.Goal.LEVEL_ALL), here so --level parses without the model;
#: test_tuner_cli checks they agree.
LEVEL_ALL = 255
#: tuning.LAW_PROFILES (the first is the default), here for the same reason.
LAW_CHOICES = ("tracking_p", "paper")


def status_name(status: int) -> str:
    from action_msgs.msg import GoalStatus

    names = {
        GoalStatus.STATUS_SUCCEEDED: "succeeded",
        GoalStatus.STATUS_CANCELED: "cancelled",
        GoalStatus.STATUS_ABORTED: "aborted",
    }
    return names.get(status, f"status {status}")


def level_arg(text: str) -> int:
    """US, CCS, CCPM, ALL (any case) or a number (checked with the rest of the goal)."""
    from hybrid_mt_control.gains import LEVELS  # numpy only

    name = text.strip().upper()
    if name == "ALL":
        return LEVEL_ALL
    if name in LEVELS:
        return LEVELS[name]
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected US, CCS, CCPM, ALL or a number, got {text!r}"
        ) from None


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="tune_gains",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--trajectory",
        nargs="+",
        default=["three"],
        help="one, two, three, CSV paths (t_s,x_mm,...,gamma_rad) or part programs (.ngc), "
        "readable by the server (sent as absolute paths); several: one gains set tuned over them "
        "all (a family: the worst path's lag counts)",
    )
    parser.add_argument(
        "--name",
        default=None,
        help="name of the files (gains_<name>.yaml); default: the trajectory's, or the names "
        "joined by '+'",
    )
    parser.add_argument(
        "--fixed-gains",
        type=Path,
        default=None,
        metavar="GAINS_YAML",
        help="hold the gains of this file's control_level and below (its Kc and Kp, and Ke if "
        "CCS) and tune from the next level on (e.g. a partial result written with --force)",
    )
    parser.add_argument(
        "--level",
        type=level_arg,
        default="ALL",  # argparse passes a default string through level_arg too
        help="tune up to this level: US, CCS, CCPM or ALL (= CCPM)",
    )
    parser.add_argument(
        "--law",
        default=LAW_CHOICES[0],
        choices=LAW_CHOICES,
        help="law profile: tracking_p adds a proportional term Kp on the tracking error, tuned "
        "with Kc at US (a departure from the paper); paper is the paper's law, Kc alone (Kp = 0)",
    )
    parser.add_argument("--seed", type=int, default=1, help="GA seed")
    parser.add_argument("--population", type=int, default=0, help="0 = paper default 40")
    parser.add_argument("--generations", type=int, default=0, help="0 = paper default 60")
    parser.add_argument(
        "--bits", type=int, default=0, help="string bits per gain, 0 = paper default 20"
    )
    parser.add_argument(
        "--pc", type=float, default=0.0, help="crossover rate, 0 = paper default 0.85"
    )
    parser.add_argument(
        "--pm", type=float, default=0.0, help="mutation rate, 0 = paper default 0.006"
    )
    parser.add_argument("--elitism", type=int, default=0, help="0 = paper-exact (no elite)")
    parser.add_argument(
        "--output-dir", type=Path, default=Path("out/tuning"), help="folder for the results"
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="when a level finds nothing usable, write the levels before it (a partial result; "
        "without --force nothing is written and the exit status is 1)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        help="seconds to wait for the action server and its goal response",
    )
    return parser.parse_args(argv)


def fixed_gains(path: Path | None) -> GainArrays:
    """The goal's fixed_gains from --fixed-gains: the file's gains of its control_level and
    below (GoalError naming the file when it cannot say which levels it holds)."""
    from hybrid_mt_ga.gains_file import read_gains_file
    from hybrid_mt_ga.tuning_goal import GainArrays, GoalError

    if path is None:
        return GainArrays()
    held = read_gains_file(path)  # GainsFileError names the file and the field
    if held.level is None:
        raise GoalError(f"--fixed-gains {path}: has no control_level, so no level to hold")
    if held.level == "CCPM":
        raise GoalError(f"--fixed-gains {path}: holds CCPM already: nothing left to tune")
    gains = held.applied()
    return GainArrays(kc=list(gains.kc), ke=list(gains.ke), kv=[0.0] * 6, kp=list(gains.kp))


def goal_fields(args: argparse.Namespace) -> GoalFields:
    from hybrid_mt_control.trajectories import PAPER_TRAJECTORIES
    from hybrid_mt_ga.tuning_goal import GoalFields

    # The server's cwd is not ours: a path goes as an absolute one.
    specs = [
        os.path.abspath(os.path.expanduser(s)) if s not in PAPER_TRAJECTORIES and s.strip() else s
        for s in args.trajectory
    ]
    return GoalFields(
        trajectory=specs[0] if len(specs) == 1 else "",
        trajectories=specs if len(specs) > 1 else [],
        control_level=args.level,
        population=args.population,
        generations=args.generations,
        bits_per_gain=args.bits,
        crossover_rate=args.pc,
        mutation_rate=args.pm,
        elitism=args.elitism,
        seed=args.seed,
        fixed_gains=fixed_gains(args.fixed_gains),
        law=args.law,
    )


def goal_message(fields: GoalFields) -> TuneGains.Goal:
    from hybrid_mt_msgs.action import TuneGains

    goal = TuneGains.Goal(
        trajectory=fields.trajectory,
        trajectories=list(fields.trajectories),
        control_level=fields.control_level,
        population=fields.population,
        generations=fields.generations,
        bits_per_gain=fields.bits_per_gain,
        crossover_rate=float(fields.crossover_rate),
        mutation_rate=float(fields.mutation_rate),
        elitism=fields.elitism,
        seed=fields.seed,
        law=fields.law,
    )
    for name in ("range_min", "range_max", "fixed_gains"):
        source, target = getattr(fields, name), getattr(goal, name)
        for family in ("kc", "ke", "kv", "kp"):
            setattr(target, family, [float(v) for v in getattr(source, family)])
    return goal


class TuneGainsClient:
    def __init__(self, node, args: argparse.Namespace, job: TuningJob, fields: GoalFields):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.action import ActionClient

        from hybrid_mt_control.gains import LEVEL_NAMES
        from hybrid_mt_control.graph_interface import ACTION_TUNE
        from hybrid_mt_ga.gain_tuner_node import FEEDBACK_QOS
        from hybrid_mt_msgs.action import TuneGains

        self.level_names = LEVEL_NAMES
        self.node, self.args, self.job, self.fields = node, args, job, fields
        self.name = args.name or job.name  # of the files written
        self.client = ActionClient(
            node, TuneGains, ACTION_TUNE, feedback_sub_qos_profile=FEEDBACK_QOS
        )
        self.history: dict[int, list] = {}
        self.interrupts = 0
        self.rejections_seen = None  # goals_rejected in the server's latest /diagnostics
        self.last_rejection = ""
        self.tty = sys.stderr.isatty()
        node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 10)

    def on_sigint(self, _signum, _frame):
        self.interrupts += 1

    def on_diagnostics(self, msg: DiagnosticArray):
        for status in msg.status:
            if status.hardware_id != "gain_tuner":
                continue
            values = {kv.key: kv.value for kv in status.values}
            try:
                self.rejections_seen = int(values.get("goals_rejected", "0"))
            except ValueError:
                continue
            self.last_rejection = values.get("last_rejection", "")

    def on_feedback(self, wrapped):
        f = wrapped.feedback
        self.history.setdefault(f.control_level, []).append(f)
        line = (
            f"  {self.level_names.get(f.control_level, f.control_level):>4}  generation "
            f"{f.generation:3d}/{f.generations}  best cost {f.best_cost:.6g}  mean "
            f"{f.mean_cost:.6g}  best so far {f.best_cost_so_far:.6g}"
        )
        sys.stderr.write(f"\r{line}   " if self.tty else line + "\n")
        sys.stderr.flush()

    def spin_until(self, done, timeout_s: float | None = None) -> bool:
        import rclpy

        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not done():
            if deadline is not None and time.monotonic() > deadline:
                return False
            rclpy.spin_once(self.node, timeout_sec=0.05)
        return True

    def run(self) -> int:
        import rclpy

        from hybrid_mt_control.graph_interface import ACTION_TUNE

        args, job = self.args, self.job
        if (
            not self.spin_until(
                lambda: self.client.server_is_ready() or self.interrupts, args.timeout
            )
            or self.interrupts
        ):
            if not self.interrupts:
                print(
                    f"tune_gains: no action server on {ACTION_TUNE} within {args.timeout:g} s "
                    "(is gain_tuner running, in this ROS_DOMAIN_ID?)",
                    file=sys.stderr,
                )
            return EXIT_INVALID
        print(f"tune_gains: sending goal to {ACTION_TUNE}: {job.describe()}")
        rejections_before = self.rejections_seen
        send = self.client.send_goal_async(
            goal_message(self.fields), feedback_callback=self.on_feedback
        )
        if not self.spin_until(send.done, args.timeout):
            print(f"tune_gains: no goal response within {args.timeout:g} s", file=sys.stderr)
            return EXIT_INVALID
        handle = send.result()
        if not handle.accepted:
            # The reason is in the server's log and its /diagnostics (published on rejection and
            # then every second; a CLI just started may match the publisher only after the first).
            # A status counting no more rejections than before the goal was sent (or none, when
            # no status had come before) was published before this rejection: wait for a newer one.
            self.spin_until(
                lambda: (
                    self.rejections_seen is not None
                    and self.rejections_seen > (rejections_before or 0)
                ),
                5.0,
            )
            reason = self.last_rejection or "see the gain_tuner log"
            print(f"tune_gains: goal rejected by the server: {reason}", file=sys.stderr)
            return EXIT_INVALID
        result_future = handle.get_result_async()
        cancel_sent = False
        while not result_future.done():
            rclpy.spin_once(self.node, timeout_sec=0.05)
            if self.interrupts and not cancel_sent:
                cancel_sent = True
                sys.stderr.write(
                    ("\n" if self.tty else "") + "tune_gains: cancelling; waiting for "
                    "the best gains so far (Ctrl-C again to stop waiting)\n"
                )
                handle.cancel_goal_async()
            if self.interrupts > 1:
                print(
                    "tune_gains: stopped waiting; the goal was cancelled, nothing written",
                    file=sys.stderr,
                )
                return EXIT_STOPPED
        if self.tty:
            sys.stderr.write("\n")
        wrapped = result_future.result()
        return self.report(wrapped.status, wrapped.result)

    def report(self, status: int, result: TuneGains.Result) -> int:
        from action_msgs.msg import GoalStatus

        from hybrid_mt_control.graph_interface import ACTION_TUNE
        from hybrid_mt_ga.closed_loop import MachineModel
        from hybrid_mt_ga.gain_tuner_node import MESSAGE_CANCELLED
        from hybrid_mt_ga.gains_file import write_gains_file
        from hybrid_mt_ga.seed_campaign import SeedCampaign
        from hybrid_mt_ga.tuning_messages import NOTHING_USABLE, outcome_from_result
        from hybrid_mt_ga.tuning_report import campaign_record

        level_names = self.level_names
        job, out_dir, name = self.job, self.args.output_dir, self.name
        named = status_name(status)
        cancelled = status == GoalStatus.STATUS_CANCELED or result.message == MESSAGE_CANCELLED
        # The server ran to the end but its gains are not usable: not a stop of the goal.
        unusable = not cancelled and result.message.startswith(NOTHING_USABLE)
        if not result.levels:
            print(
                f"tune_gains: goal {named}: {result.message}; no gains to write",
                file=sys.stderr,
            )
            return EXIT_STOPPED
        outcome = outcome_from_result(result, job, cancelled, self.history)
        print_levels(outcome, level_names)
        written, refusal = written_outcome(outcome, self.args.force)
        if written is None:
            hint = " (--force writes the levels before it)" if outcome.usable_levels else ""
            stopped = "" if unusable else f" (goal {named}: {result.message})"
            print(
                f"tune_gains: nothing usable for {name}: {refusal}; nothing written"
                + hint
                + stopped,
                file=sys.stderr,
            )
            return EXIT_STOPPED
        final_level = written.levels[-1].level
        if refusal:
            print(
                f"tune_gains: warning: partial result for {name} (--force): {refusal}; "
                f"writing the gains of {level_names[final_level]}",
                file=sys.stderr,
            )
        note = (
            f"\nCANCELLED in {level_names[final_level]}: the best gains found before the cancel."
            if cancelled
            else ""
        )
        yaml_path = out_dir / f"gains_{name}.yaml"
        write_gains_file(
            yaml_path,
            written.gains,
            final_level,
            f"CCPM gains tuned by gain_tuner ({ACTION_TUNE}) on {job.label}, seed "
            f"{job.settings.seed}" + (f", a partial result: {refusal}" if refusal else "") + "."
            f"{note}\nArrays ordered x, y, z, alpha, beta, gamma.",
        )
        document = campaign_record(
            SeedCampaign(written.trajectory, [written]), job.settings, job.paths, MachineModel()
        )
        document.update(
            status=named,
            success=bool(result.success),
            message=result.message,
            bits_per_gain=job.bits_per_gain,
            server_wall_time_s=result.wall_time_s,
            action=ACTION_TUNE,
        )
        json_path = out_dir / f"tuning_{name}.json"
        json_path.write_text(json.dumps(document, indent=2))
        print(f"  wrote {yaml_path} and {json_path}")
        if status == GoalStatus.STATUS_SUCCEEDED and result.success:
            print(
                f"tune_gains: {result.message} ({result.evaluations} evaluations, "
                f"{result.wall_time_s:.1f} s)"
            )
            return EXIT_OK
        if unusable:  # --force wrote the partial result: done, as tune_offline
            return EXIT_OK
        print(
            f"tune_gains: goal {named}: {result.message} (best gains so far written, "
            f"{level_names[final_level]} reached)",
            file=sys.stderr,
        )
        return EXIT_STOPPED


def print_levels(outcome: TuningOutcome, level_names) -> None:
    """One line per level (of a family: the worst path's figures), then each path's."""
    for lv in outcome.levels:
        print(
            f"  {level_names[lv.level]:>4}: {'worst path: ' if lv.per_path else ''}IAE "
            f"{lv.iae_position_mm:.4f} mm / {lv.iae_orientation_rad:.5f} rad, "
            f"Er,max {lv.er_max_position_mm:.4f} mm / {lv.er_max_orientation_rad:.5f} rad, "
            f"{lv.evaluations} evaluations, {lv.wall_time_s:.1f} s"
            + (f", on bound: {', '.join(lv.gains_on_bound)}" if lv.gains_on_bound else "")
            + ("" if lv.usable else "; NOT USABLE")
        )
    for row in outcome.levels[-1].per_path:
        print(
            f"        {row['trajectory']}: IAE {row['iae_position_mm']:.4f} mm, Er,max "
            f"{row['er_max_position_mm']:.4f} mm"
        )


def written_outcome(outcome: TuningOutcome, force: bool) -> tuple[TuningOutcome | None, str]:
    """What tune_gains writes of ``outcome``, by tune_offline's rule, and why not all of it
    ('' when usable): all of it when usable; otherwise nothing (None), or with ``force`` the
    levels before the first that is not usable (a partial result), if any."""
    from hybrid_mt_ga.tuning_report import refusal_of

    if outcome.usable:
        return outcome, ""
    partial = outcome.usable_levels
    return (replace(outcome, levels=partial) if force and partial else None), refusal_of(outcome)


def main(argv=None) -> int:
    args = parse_args(argv)
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from hybrid_mt_control.graph_interface import end_process_middleware
    from hybrid_mt_ga.gains_file import GainsFileError
    from hybrid_mt_ga.tuner_cli import NAME_PATTERN
    from hybrid_mt_ga.tuning_goal import GoalError, resolve_goal

    if args.name is not None and not NAME_PATTERN.fullmatch(args.name):
        print(
            f"tune_gains: invalid goal: --name {args.name!r}: letters, digits, '_', '-' and '+' "
            "only",
            file=sys.stderr,
        )
        return EXIT_INVALID
    try:
        fields = goal_fields(args)
        job = resolve_goal(fields)
    except (GoalError, GainsFileError) as exc:
        print(f"tune_gains: invalid goal: {exc}", file=sys.stderr)
        return EXIT_INVALID
    # Our own SIGINT handler: Ctrl-C cancels the goal instead of shutting rclpy down.
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"tune_gains_{os.getpid()}")
    client = TuneGainsClient(node, args, job, fields)
    previous = signal.signal(signal.SIGINT, client.on_sigint)
    code = EXIT_STOPPED
    try:
        code = client.run()
        return code
    finally:
        signal.signal(signal.SIGINT, previous)
        end_process_middleware(node, code)


if __name__ == "__main__":
    raise SystemExit(main())
