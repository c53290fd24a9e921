"""The ``sephyr`` command line."""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import signal
import sys
from pathlib import Path

from . import __version__
from .errors import INPUT_ERRORS, ConfigError, PluginError, SephyrError, as_config_error

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_INTERRUPTED, EXIT_TERMINATED = 130, 143  # 128 + SIGINT, 128 + SIGTERM, as a shell reports them


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        allow_abbrev=False,  # `--worker 2` must not pass for --workers
        prog="sephyr",
        description="Collision avoidance in optimal control with decoupled separating hyperplanes.",
    )
    parser.add_argument("--debug", action="store_true", help="show Python tracebacks for unexpected errors")
    parser.add_argument("--version", action="version", version=f"sephyr {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p_solve = sub.add_parser("solve", allow_abbrev=False, help="solve one planning problem from a TOML config")
    _config_arguments(p_solve)
    p_solve.add_argument("--out", help="write the result JSON here (default: print the summary only)")
    p_solve.add_argument("--plot", help="write a PNG figure of the trajectory and obstacles (needs matplotlib)")
    p_solve.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p_solve.add_argument(
        "-v", "--verbose", action="store_true", help="show the NLP solver's own log (Ipopt: print_level 5)"
    )

    p_mpc = sub.add_parser(
        "mpc",
        allow_abbrev=False,
        help="re-plan in a closed loop (receding horizon): solve, apply the first control(s), advance robot and "
        "obstacles, solve again, until the goal ([mpc] section: docs/moving.md)",
    )
    _config_arguments(p_mpc)
    p_mpc.add_argument("--out", help="write the closed loop as JSON here, rewritten after every step")
    p_mpc.add_argument("--plot", help="write a figure of the executed motion (needs matplotlib)")
    p_mpc.add_argument("--animate", metavar="FILE.gif", help="write a GIF of the loop, one frame per plan")
    p_mpc.add_argument("--quiet", action="store_true", help="no line per step, no summary")

    p_plugins = sub.add_parser(
        "plugins", allow_abbrev=False, help="list every plugin kind with its registered names and providers"
    )
    p_plugins.add_argument("--kind", help="only this kind")
    p_plugins.add_argument("--options", action="store_true", help="print every config key of every plugin (Markdown)")

    p_study = sub.add_parser("study", allow_abbrev=False, help="run every case of a study file, resumable")
    p_study.add_argument("study", help="path to the study TOML")
    p_study.add_argument("--out", required=True, help="results folder (results.parquet, study.toml, environment.json)")
    p_study.add_argument("--workers", type=int, help="worker processes (default: the study's [executor], else 1)")
    p_study.add_argument("--executor", help="where cases run: 'local' (default) or 'dask', or a third-party executor")
    p_study.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786 (executor 'dask')")
    p_study.add_argument(
        "--resume",
        action="store_true",
        help="continue the same study: skip the cases in the results table, run crashed ones again",
    )
    p_study.add_argument(
        "--extend",
        action="store_true",
        help="add the cases of a changed study definition to a folder that holds results (reports still compare "
        "only cases of one base config)",
    )
    p_study.add_argument("--no-progress", action="store_true", help="no progress line")
    p_study.add_argument(
        "--flush-every",
        type=int,
        default=20,
        metavar="N",
        help="rewrite results.parquet once N cases and a tenth of the table finished since its last write (default 20; "
        "every case is journaled at once)",
    )

    p_report = sub.add_parser("report", allow_abbrev=False, help="write report.md and figures for a study's results")
    p_report.add_argument("out", help="the study's results folder")
    p_report.add_argument(
        "--baseline", help="formulation the others are compared with (default: coupled, when the study has it)"
    )

    p_check = sub.add_parser(
        "check",
        allow_abbrev=False,
        help="validate a config as a solve would (plugins, scene, start and goal, NLP and solver built, nothing "
        "solved) and print it with every default filled in",
    )
    _config_arguments(p_check)
    p_check.add_argument("--json", action="store_true", help="print strict JSON instead of TOML")

    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its message
        return EXIT_BAD_INPUT if exc.code else EXIT_OK
    stop = args.stop = _StopSignals(cooperative=args.command == "mpc")
    try:
        with stop:
            return _dispatch(args)
    except INPUT_ERRORS as exc:
        print(f"sephyr: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (PluginError, SephyrError) as exc:
        print(f"sephyr: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT if isinstance(exc, PluginError) else EXIT_FAILED
    except KeyboardInterrupt:
        print("sephyr: terminated" if stop.signal == signal.SIGTERM else "sephyr: interrupted", file=sys.stderr)
        return stop.exit_code
    except BrokenPipeError:  # the reader went away (`| head`): stop quietly, and keep Python's exit flush quiet
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (AttributeError, OSError, ValueError):
            pass
        return EXIT_FAILED
    except OSError as exc:
        if exc.errno not in NO_ROOM:
            return _internal_error(args, exc)
        where = f" writing {exc.filename}" if exc.filename else ""
        print(
            f"sephyr: error: no room left{where}: {exc.strerror} (the disk, a quota or the file-size limit); what "
            "was written before is intact (results are replaced only once complete): free some space and run "
            "again (`--resume` for a study)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    except Exception as exc:  # last line of defence: no traceback for users unless asked
        return _internal_error(args, exc)


#: the errors of a write that found no room: a full disk, a quota, the file-size limit (ulimit -f)
NO_ROOM = (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)


def _internal_error(args, exc: BaseException) -> int:
    if args.debug or os.environ.get("SEPHYR_DEBUG"):
        raise exc
    print(
        f"sephyr: internal error: {type(exc).__name__}: {exc} (run with --debug for the traceback, and please "
        "report it)",
        file=sys.stderr,
    )
    return EXIT_FAILED


class _StopSignals:
    """While active, SIGTERM (a scheduler's or ``kill``'s stop) is handled as Ctrl-C.

    By default both raise KeyboardInterrupt at once. ``cooperative`` (the closed loop): the first signal only
    asks the command to stop at its next safe point (``requested``; a running solve stops at its next
    iteration), because an exception raised at an arbitrary point inside CasADi's Python wrappers comes out
    as a TypeError or SystemError; a second signal interrupts at once.
    """

    def __init__(self, cooperative: bool = False):
        self.cooperative = cooperative
        self.signal: int | None = None  # the first signal received
        self._previous: dict[int, object] = {}

    @property
    def requested(self) -> bool:
        return self.signal is not None

    @property
    def exit_code(self) -> int:
        return EXIT_TERMINATED if self.signal == signal.SIGTERM else EXIT_INTERRUPTED

    def _handle(self, signum, frame) -> None:
        first = self.signal is None
        if first:
            self.signal = signum
        if not (self.cooperative and first):
            raise KeyboardInterrupt

    def __enter__(self):
        signals = (signal.SIGTERM, signal.SIGINT) if self.cooperative else (signal.SIGTERM,)
        with contextlib.suppress(ValueError):  # not the main thread (sephyr.cli.main called from a thread)
            self._previous = {s: signal.signal(s, self._handle) for s in signals}
        return self

    def __exit__(self, *exc) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)


def _dispatch(args) -> int:
    if args.command == "solve":
        return _solve(args)
    if args.command == "mpc":
        return _mpc(args)
    if args.command == "plugins":
        return _plugins(args)
    if args.command == "study":
        return _study(args)
    if args.command == "report":
        return _report(args)
    return _check(args)


def _config_arguments(parser: argparse.ArgumentParser) -> None:
    """The config path and its ``--set`` overrides, as ``solve`` and ``check`` take them."""
    parser.add_argument("config", help="path to the TOML config")
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a config value (TOML syntax), repeatable",
    )


def _solve(args) -> int:
    from .config import load_config
    from .progress import SolveProgress
    from .solve import solve

    config = load_config(args.config, args.overrides)
    if args.verbose:
        if "print_level" not in config["solver"]:
            raise ConfigError(
                "--verbose",
                f"solver {config['solver']['name']!r} has no print_level option",
                accepted=f"--set for its own log options ({', '.join(sorted(config['solver']))})",
            )
        try:  # where the config keeps the solver's options: its own table ([solver.ipopt]), or beside its name
            config = load_config(args.config, [*args.overrides, f"solver.{config['solver']['name']}.print_level=5"])
        except ConfigError:
            config = load_config(args.config, [*args.overrides, "solver.print_level=5"])
    _check_outputs(args)  # before solving: a bad path must not cost the solve
    progress = None if args.quiet or args.verbose else SolveProgress()  # --verbose: the solver's own log
    try:
        result = solve(config, progress=progress)
    except INPUT_ERRORS as exc:  # raised while building plugins: point at its origin too
        raise config.locate(as_config_error(exc)) from None
    finally:
        if progress is not None:
            progress.close()
    if args.out:
        result.write(args.out)
    if args.plot:
        from .plotting import plot_result

        plot_result(result, Path(args.plot))
    if not args.quiet:
        print(result.summary())
        if args.out:
            print(f"  result written to {args.out}")
    return EXIT_OK if result.success else EXIT_FAILED


def _mpc(args) -> int:
    from .config import load_config
    from .mpc import RecedingHorizon, print_progress

    config = load_config(args.config, args.overrides)
    _check_outputs(args)
    if args.animate:
        from .plotting import check_animation_path

        check_animation_path(args.animate)
    try:
        loop = RecedingHorizon(config)
    except INPUT_ERRORS as exc:
        raise config.locate(as_config_error(exc)) from None
    result = loop.run(out=args.out, progress=None if args.quiet else print_progress, stop=lambda: args.stop.requested)
    if args.plot:
        result.plot(args.plot)
    if args.animate:
        result.animate(args.animate)
    if not args.quiet:
        print(result.summary())
        if args.out:
            print(f"  closed loop written to {args.out}")
    if result.status == "interrupted":
        return args.stop.exit_code
    return EXIT_OK if result.success else EXIT_FAILED


def _check_outputs(args) -> None:
    """--out and --plot are writable, distinct, and neither is the config file."""
    from .files import check_output_path, is_special

    if args.out:
        check_output_path(args.out, "--out")
    if args.plot:
        from .plotting import check_plot_path

        check_plot_path(args.plot)
    named = [(k, Path(v)) for k, v in (("--out", args.out), ("--plot", args.plot)) if v]
    config = Path(args.config)
    for key, path in named:
        if not is_special(path) and config.exists() and path.exists() and path.samefile(config):
            raise ConfigError(
                key, f"{path} is the config file itself", accepted="another path (it would be overwritten)"
            )
    if len(named) == 2 and not is_special(named[0][1]):
        out, plot = named[0][1], named[1][1]
        if os.path.realpath(out) == os.path.realpath(plot):
            raise ConfigError("--plot", f"{plot} is also --out", accepted="another path for the figure")


def _plugins(args) -> int:
    from .interfaces import KINDS
    from .manager import default_manager

    manager = default_manager()
    if args.options:
        from .option_reference import config_reference

        print(config_reference(manager), end="")
        return EXIT_OK
    if args.kind and args.kind not in KINDS:
        raise ConfigError("--kind", f"got {args.kind!r}", accepted=", ".join(KINDS))
    kinds = [args.kind] if args.kind else list(KINDS)
    for kind in kinds:
        registry = manager.registry(kind)
        print(f"{kind}:")
        for name, cls in registry:
            print(f"  {name:<20} {registry.provider(name):<24} {cls.summary}")
        if not len(registry):
            print("  (none)")
    if "hyperplane" in kinds and "qp" in manager.registry("hyperplane"):
        import qpsolvers

        print(f"qp solvers (hyperplanes.*.solver for backend 'qp'): {', '.join(sorted(qpsolvers.available_solvers))}")
    blocked = manager.blocked
    if blocked:
        print(f"blocked: {', '.join(blocked)}")
    return EXIT_OK


def _study(args) -> int:
    from .studies import load_study, make_executor, run_study

    study = load_study(args.study)
    settings = dict(study.executor or {})
    name = args.executor or settings.pop("name", "local")
    if args.executor and args.executor != (study.executor or {}).get("name", "local"):
        settings = {}  # another executor than the file's: its options do not apply
    if args.workers is not None:
        settings["workers"] = args.workers
    if args.scheduler is not None:
        settings["scheduler"] = args.scheduler
    executor = make_executor(name, settings, key="--executor" if args.executor else "executor")
    workers, cores = getattr(executor, "workers", 1), os.cpu_count() or 1
    if workers > 1 and workers >= cores:
        print(
            f"sephyr: note: {workers} workers on {cores} cores: the cases compete for them (and with this driver), "
            "so their wall times are inflated; a study that compares times wants fewer workers than cores",
            file=sys.stderr,
        )
    table = run_study(
        study,
        args.out,
        executor=executor,
        resume=args.resume,
        extend=args.extend,
        progress=not args.no_progress,
        flush_every=args.flush_every,
    )
    ok = sum(bool(r.get("success")) for r in table.rows)
    print(
        f"{len(table)} cases in {args.out}/results.parquet, {ok} successful; `sephyr report {args.out}` writes the "
        "report"
    )
    return EXIT_OK


def _report(args) -> int:
    from .studies import make_report

    path = make_report(args.out, args.baseline)
    print(f"report written to {path}")
    return EXIT_OK


def _check(args) -> int:
    import json

    from .config import load_config, to_toml
    from .planner import Planner
    from .result import json_safe

    config = load_config(args.config, args.overrides)
    try:  # every validation a solve runs before solving: plugins, scene, start and goal, the NLP and solver
        Planner(config)
    except INPUT_ERRORS as exc:
        raise config.locate(as_config_error(exc)) from None
    if args.json:
        print(
            json.dumps(json_safe(config.to_dict()), indent=2, allow_nan=False)
        )  # strict JSON: inf as "inf", as results write it
    else:
        print(to_toml(config.to_dict()), end="")
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
