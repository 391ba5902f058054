"""Start the graph of a ROS 2 YAML launch file without `ros2 launch`, and stop it cleanly.

`ros2 launch` is not installable from wheels, so this runner reads the same launch file
(launch/hybrid_mt.launch.yaml) and starts the same executables the way `ros2 run` resolves
them: the package prefix from the ament index, then lib/<package>/<executable>. It supports
the subset of the YAML launch format the project uses: ``arg`` (name, default), ``node`` (pkg,
exec, name, args, param entries ``{name, value}`` and ``{from: file}``, conditions ``if`` /
``unless`` as launch evaluates them: "true"/"1" or "false"/"0", any case), and the substitutions
``$(var NAME)``, ``$(find-pkg-share PKG)`` and ``$(eval 'EXPR')`` (a Python expression of
literals, as launch evaluates it). Anything else is refused with a clear message.

    python -m hybrid_mt_bringup.runner trajectory:=one clock_mode:=lockstep --until-finished
"""

from __future__ import annotations

import argparse
import ast
import os
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_package_share_directory,
)

from hybrid_mt_bringup.preflight import (
    CONDITION_FALSE,
    CONDITION_TRUE,
    LaunchArgument,
    LaunchError,
    PreflightError,
    check_choice,
)

_SUBSTITUTION = re.compile(r"\$\(([^()$]*)\)")


def default_launch_file() -> Path:
    return (
        Path(get_package_share_directory("hybrid_mt_bringup")) / "launch" / "hybrid_mt.launch.yaml"
    )


def _safe_eval(expression: str):
    tree = ast.parse(expression, mode="eval")
    allowed = (
        ast.Expression,
        ast.Compare,
        ast.BoolOp,
        ast.UnaryOp,
        ast.IfExp,
        ast.Constant,
        ast.List,  # membership in a list of literals (the gains_file default)
        ast.Load,
        ast.In,
        ast.NotIn,
        ast.Eq,
        ast.NotEq,
        ast.And,
        ast.Or,
        ast.Not,
        ast.Lt,
        ast.Gt,
        ast.LtE,
        ast.GtE,
        ast.BinOp,
        ast.Add,
        ast.Sub,
        ast.Mult,
        ast.Div,
        ast.USub,
    )
    for node in ast.walk(tree):
        if not isinstance(node, allowed):
            raise LaunchError(
                f"$(eval) supports literals, comparisons and if/else only: {expression!r}"
            )
    return eval(compile(tree, "<launch eval>", "eval"), {"__builtins__": {}}, {})


def substitute(text: str, variables: dict[str, str]) -> str:
    """Resolve $(var), $(find-pkg-share) and $(eval) substitutions, innermost first."""

    def one(match: re.Match) -> str:
        kind, _, argument = match.group(1).strip().partition(" ")
        argument = argument.strip()
        if kind == "var":
            if argument not in variables:
                raise LaunchError(f"launch argument {argument!r} is not declared")
            return variables[argument]
        if kind == "find-pkg-share":
            return get_package_share_directory(argument)
        if kind == "eval":
            if len(argument) >= 2 and argument[0] == argument[-1] and argument[0] in "'\"":
                argument = argument[1:-1]
            return str(_safe_eval(argument))
        raise LaunchError(f"unsupported substitution $({match.group(1)})")

    previous = None
    while previous != text:
        previous, text = text, _SUBSTITUTION.sub(one, text)
    return text


_TRUE_VALUES, _FALSE_VALUES = CONDITION_TRUE, CONDITION_FALSE


def condition_value(text: str) -> bool:
    """Truth of a launch condition after substitution, as launch's IfCondition reads it."""
    value = str(text).strip().lower()
    if value in _TRUE_VALUES:
        return True
    if value in _FALSE_VALUES:
        return False
    raise LaunchError(f"condition must be true/1 or false/0 (any case), got {text!r}")


def _node_enabled(body: dict, variables: dict[str, str]) -> bool:
    """A node entry's ``if`` / ``unless`` attributes (both must allow it)."""
    enabled = True
    for key, wanted in (("if", True), ("unless", False)):
        if key not in body:
            continue
        text = str(body[key])
        try:
            enabled = enabled and condition_value(substitute(text, variables)) == wanted
        except LaunchError:
            # A condition that is one launch argument names it, as the preflight names others.
            match = re.fullmatch(r"\$\(var (\w+)\)", text.strip())
            if match is None:
                raise
            name = match.group(1)
            raise LaunchError(
                f"{name}:={variables.get(name)!r}: must be true or false (or 1 / 0, any case)"
            ) from None
    return enabled


@dataclass
class NodeSpec:
    package: str
    executable: str
    name: str
    params_files: list[str] = field(default_factory=list)
    params: list[tuple[str, str]] = field(default_factory=list)
    arguments: list[str] = field(default_factory=list)  # the entry's ``args``, before --ros-args
    renamed: bool = True  # the entry has a ``name``: the node is remapped to it (__node:=)

    def executable_path(self) -> Path:
        """Where `ros2 run` finds it: <package prefix>/lib/<package>/<executable>."""
        try:
            prefix = get_package_prefix(self.package)
        except PackageNotFoundError:
            raise LaunchError(
                f"package {self.package!r} is not in the ament index (AMENT_PREFIX_PATH)"
            ) from None
        path = Path(prefix) / "lib" / self.package / self.executable
        if not os.access(path, os.X_OK):
            raise LaunchError(
                f"executable {self.executable!r} not found in package {self.package!r} ({path})"
            )
        return path

    def command(self) -> list[str]:
        """The node's command line. As launch_ros does, the name/value parameters go into a
        parameter file of their own, after the ``from`` files: later files win, so a launch
        argument such as control_level overrides a value in a gains file (rcl would let a
        --params-file win over -p)."""
        cmd = [str(self.executable_path()), *self.arguments, "--ros-args"]
        if self.renamed:  # launch_ros remaps only a named node (a process of several: never)
            cmd += ["-r", f"__node:={self.name}"]
        for file in self.params_files:
            cmd += ["--params-file", file]
        if self.params:
            values = {
                key: yaml.safe_load(value) if value != "" else "" for key, value in self.params
            }
            directory = Path(tempfile.gettempdir()) / "hmt-launch-params"
            directory.mkdir(parents=True, exist_ok=True)
            handle, path = tempfile.mkstemp(prefix=f"{self.name}-", suffix=".yaml", dir=directory)
            with os.fdopen(handle, "w") as f:
                # Keyed by the node name, not "/**": rclpy lets a name-specific entry win over a
                # wildcard one whatever the file order.
                key = self.name if self.renamed else "/**"
                yaml.safe_dump({key: {"ros__parameters": values}}, f)
            cmd += ["--params-file", path]
        return cmd


def _entries(path: Path) -> list:
    document = yaml.safe_load(Path(path).read_text())
    entries = document.get("launch") if isinstance(document, dict) else None
    if not isinstance(entries, list):
        raise LaunchError(f"{path}: expected a top-level 'launch:' list")
    return entries


def _argument(body: dict) -> LaunchArgument:
    choices = body.get("choice", [])
    if not isinstance(choices, list) or not all(
        isinstance(c, dict) and "value" in c for c in choices
    ):
        raise LaunchError(f"launch argument {body['name']!r}: choice must be a list of {{value}}")
    return LaunchArgument(
        body["name"],
        None if "default" not in body else str(body["default"]),
        " ".join(str(body.get("description", "")).split()),
        tuple(str(c["value"]) for c in choices),
    )


def declared_arguments(path: Path) -> dict[str, LaunchArgument]:
    """The ``arg`` entries of a YAML launch file, by name, in file order."""
    return {
        body["name"]: _argument(body)
        for entry in _entries(path)
        for kind, body in entry.items()
        if kind == "arg"
    }


def parse_launch(path: Path, overrides: dict[str, str]) -> tuple[dict[str, str], list[NodeSpec]]:
    """(resolved arguments, node specs) of a YAML launch file with ``overrides`` of its args.
    A value outside an argument's ``choice`` list is refused, as `ros2 launch` refuses it."""
    entries = _entries(path)
    variables: dict[str, str] = {}
    nodes: list[NodeSpec] = []
    declared = set()
    for entry in entries:
        ((kind, body),) = entry.items()
        if kind == "arg":
            name = body["name"]
            declared.add(name)
            if name in overrides:
                variables[name] = overrides[name]
                try:
                    check_choice(_argument(body), overrides[name])
                except PreflightError as error:
                    raise LaunchError(str(error)) from None
            elif "default" in body:
                variables[name] = substitute(str(body["default"]), variables)
            else:
                raise LaunchError(f"launch argument {name!r} has no default and was not given")
        elif kind == "node":
            if not _node_enabled(body, variables):
                continue
            spec = NodeSpec(
                substitute(body["pkg"], variables),
                substitute(body["exec"], variables),
                substitute(body.get("name", body["exec"]), variables),
                arguments=shlex.split(substitute(str(body.get("args", "")), variables)),
                renamed="name" in body,
            )
            for param in body.get("param", []):
                if "from" in param:
                    spec.params_files.append(substitute(param["from"], variables))
                else:
                    spec.params.append((param["name"], substitute(str(param["value"]), variables)))
            nodes.append(spec)
        else:
            raise LaunchError(f"{path}: unsupported launch entry {kind!r}")
    unknown = set(overrides) - declared
    if unknown:
        raise LaunchError(
            f"unknown launch argument(s): {', '.join(sorted(unknown))}; "
            f"declared: {', '.join(sorted(declared))}"
        )
    return variables, nodes


class Graph:
    """The started processes of a launch description; stops them on exit."""

    def __init__(
        self, nodes: list[NodeSpec], env: dict | None = None, log_dir: Path | None = None
    ):
        self.nodes = nodes
        self.env = dict(os.environ if env is None else env)
        self.log_dir = log_dir
        self.processes: dict[str, subprocess.Popen] = {}

    def start(self) -> "Graph":
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        for spec in self.nodes:
            out = (
                open(self.log_dir / f"{spec.name}.log", "w")
                if self.log_dir
                else subprocess.DEVNULL
            )
            self.processes[spec.name] = subprocess.Popen(
                spec.command(), env=self.env, stdout=out, stderr=subprocess.STDOUT
            )
        return self

    def dead(self) -> dict[str, int]:
        """Processes that have exited: name -> return code."""
        return {name: p.returncode for name, p in self.processes.items() if p.poll() is not None}

    def stop(self, grace_s: float = 5.0, term_s: float = 2.0) -> dict[str, int]:
        """SIGINT every node (rclpy shuts down cleanly on it), then SIGTERM, then SIGKILL."""
        for sig, wait_s in (
            (signal.SIGINT, grace_s),
            (signal.SIGTERM, term_s),
            (signal.SIGKILL, 2.0),
        ):
            alive = [p for p in self.processes.values() if p.poll() is None]
            for p in alive:
                p.send_signal(sig)
            deadline = time.monotonic() + wait_s
            for p in alive:
                try:
                    p.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        return {name: p.returncode for name, p in self.processes.items()}

    def __enter__(self) -> "Graph":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def parse_overrides(items: list[str]) -> dict[str, str]:
    overrides = {}
    for item in items:
        name, sep, value = item.partition(":=")
        if not sep or not name:
            raise LaunchError(f"launch arguments are name:=value, got {item!r}")
        overrides[name] = value
    return overrides


_EXCEPTION_LINE = re.compile(r"^([A-Za-z_][\w.]*(Error|Exception|Exit|Interrupt))(: (.*))?$")
_LOG_PROBLEM = re.compile(r"^\[(ERROR|FATAL)\] \[[\d.]+\] \[[^\]]*\]: (.*)$")


def exit_reason(log_text: str) -> str:
    """The one line that says why a node exited, from its log: its own ``not started:`` line,
    else the last exception of a traceback, else its last ERROR/FATAL log line, else its last
    line."""
    lines = [line.rstrip() for line in log_text.splitlines() if line.strip()]
    for line in reversed(lines):
        if ": not started: " in line:
            return line.split(": not started: ", 1)[1]
    if any(line.startswith("Traceback (most recent call last)") for line in lines):
        for line in reversed(lines):
            match = _EXCEPTION_LINE.match(line)
            if match:
                return f"{match.group(1)}: {match.group(4)}" if match.group(4) else line
    for line in reversed(lines):
        match = _LOG_PROBLEM.match(line)
        if match:
            return match.group(2)
    return lines[-1] if lines else "no output"


def describe_exits(graph: "Graph", dead: dict[str, int]) -> list[str]:
    """``node exited with status N: reason`` for each node in ``dead``."""
    out = []
    for name, code in sorted(dead.items()):
        log = graph.log_dir / f"{name}.log" if graph.log_dir is not None else None
        try:
            reason = exit_reason(log.read_text(errors="replace")) if log else "no log"
        except OSError:
            reason = "no log"
        where = f" (log {log})" if log else ""
        if code is not None and code < 0:
            try:
                how = f"was killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"was killed by signal {-code}"
            out.append(f"{name} {how}{where}")
        else:
            out.append(f"{name} exited with status {code}: {reason}{where}")
    return out


def show_arguments(path: Path) -> str:
    """Every launch argument with its default, choices and description (--show-args)."""
    lines = []
    for argument in declared_arguments(path).values():
        head = f"{argument.name} (default: {argument.default!r}"
        if argument.choices:
            head += f"; choices: {', '.join(argument.choices)}"
        lines.append(head + ")")
        lines.append(f"    {argument.description}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="runner",
        description=__doc__.splitlines()[0]
        + " Every argument is checked before any node starts; `--show-args` lists them.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "arguments", nargs="*", help="launch arguments, name:=value (see --show-args)"
    )
    parser.add_argument(
        "--launch-file", type=Path, default=None, help="default: hybrid_mt_bringup's launch file"
    )
    parser.add_argument(
        "--show-args",
        action="store_true",
        help="list every launch argument with its default, choices and description, and exit",
    )
    parser.add_argument(
        "--until-finished",
        action="store_true",
        help="stop the graph when the controller reports FINISHED or HOLD",
    )
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds before giving up")
    parser.add_argument(
        "--log-dir", type=Path, default=Path("out/logs"), help="one log file per node"
    )
    args = parser.parse_args(argv)
    launch_file = args.launch_file or default_launch_file()
    try:
        if args.show_args:
            print(show_arguments(launch_file))
            return 0
        overrides = parse_overrides(args.arguments)
        gated = (
            args.until_finished
            and overrides.get("clock_mode", "lockstep") == "lockstep"
            and "lockstep_autostart" not in overrides
        )
        if gated:  # the monitor starts the run once it sees every publisher: nothing is missed
            overrides["lockstep_autostart"] = "false"
        variables, nodes = parse_launch(launch_file, overrides)
        from hybrid_mt_bringup.preflight import check_launch_arguments

        check_launch_arguments(variables, declared_arguments(launch_file), nodes)
    except (LaunchError, PreflightError, OSError, KeyError) as exc:
        print(f"runner: error: {exc}", file=sys.stderr)
        return 2
    print("runner: " + ", ".join(f"{k}={v}" for k, v in variables.items()))
    graph = Graph(nodes, log_dir=args.log_dir)
    stop = {"now": False}

    def on_signal(signum, _frame):
        stop["now"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    started = ", ".join(f"{s.name} ({s.package}/{s.executable})" for s in nodes)

    def report_exits(dead: dict[str, int]) -> None:
        for line in describe_exits(graph, dead):
            print(f"runner: error: {line}", file=sys.stderr)

    try:
        if args.until_finished:
            from hybrid_mt_bringup.monitor import run_summary, wait_until_finished

            outcome = wait_until_finished(
                graph,
                args.timeout,
                stop,
                start=lambda: (graph.start(), print(f"runner: started {started}")),
                start_lockstep=gated,
                await_diagnostics=True,
            )
            if outcome.dead:
                report_exits(outcome.dead)
            print(f"runner: {outcome.summary()}")
            for line in run_summary(outcome):
                print(f"runner: {line}")
            return 0 if outcome.finished else 1
        graph.start()
        print(f"runner: started {started}")
        deadline = time.monotonic() + args.timeout
        while not stop["now"] and time.monotonic() < deadline:
            dead = graph.dead()
            if dead:
                report_exits(dead)
                return 1
            time.sleep(0.1)
        return 0
    finally:
        # A graph that lost a node is stopped at once: a machine missing one part of its loop
        # must not keep moving (the nodes take 0.2-1.0 s from SIGINT to exit).
        codes = graph.stop(1.0, 0.5) if graph.dead() else graph.stop()
        print("runner: stopped " + ", ".join(f"{k} ({v})" for k, v in codes.items()))


if __name__ == "__main__":
    raise SystemExit(main())
