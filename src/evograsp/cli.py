"""The ``evograsp`` command: one entry point, one sub-command module per task.

Every bad input ends the same way: one line on stderr (``evograsp: error: …``), no traceback, exit
status 2, nothing written. That covers :class:`~evograsp.errors.EvograspError` raised by the library
and the command line's own usage errors (an unknown option, a value that is not a number, a value out
of an option's range).
"""

from __future__ import annotations

import sys

import typer

from evograsp.errors import EvograspError

app = typer.Typer(
    name="evograsp",
    help="Dexterous ShadowHand grasp generation that learns from feedback.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

USAGE_STATUS = 2


def _register() -> None:
    # Each command group lives in its own module under evograsp.commands.
    from evograsp.commands import data_cmd, info_cmd

    info_cmd.register(app)
    data_cmd.register(app)
    for name in (
        "eval_cmd",
        "grasp_cmd",
        "train_cmd",
        "evolve_cmd",
        "label_cmd",
        "view_cmd",
        "demo_cmd",
        "bench_cmd",
        "export_cmd",
    ):
        try:
            module = __import__(f"evograsp.commands.{name}", fromlist=["register"])
        except ModuleNotFoundError as e:
            if e.name == f"evograsp.commands.{name}":
                continue  # command not part of this build
            raise
        module.register(app)


def _is(e: BaseException, class_name: str) -> bool:
    # by name: typer ≥ 0.2x raises its vendored click's exceptions (typer._click), older typers click's
    # own, and neither is an instance of the other's classes
    return any(c.__name__ == class_name for c in type(e).__mro__)


def _usage_line(e: Exception) -> str:
    ctx = getattr(e, "ctx", None)
    hint = f" (see '{ctx.command_path} --help')" if ctx is not None and getattr(ctx, "command_path", "") else ""
    message = " ".join(e.format_message().split())  # click may wrap a message over lines
    return f"evograsp: error: {message}{hint}"


def main(argv: list[str] | None = None) -> int:
    _register()
    try:
        app(args=argv, standalone_mode=False)
    except EvograspError as e:
        print(f"evograsp: error: {' '.join(str(e).split())}", file=sys.stderr)
        return USAGE_STATUS
    except KeyboardInterrupt:
        print("evograsp: interrupted", file=sys.stderr)
        return 130
    except SystemExit as e:  # typer/click exit paths
        return int(e.code or 0)
    except Exception as e:
        if _is(e, "NoArgsIsHelpError"):  # plain `evograsp` (or a group alone): its help, as click does
            if e.format_message().strip():  # typer's rich help is already printed; click's is the message
                e.show()
            return USAGE_STATUS
        if _is(e, "UsageError"):
            print(_usage_line(e), file=sys.stderr)
            return USAGE_STATUS
        if _is(e, "ClickException"):
            print(f"evograsp: error: {' '.join(e.format_message().split())}", file=sys.stderr)
            return getattr(e, "exit_code", 1)
        if _is(e, "Abort"):
            return 1
        if _is(e, "Exit"):
            return int(getattr(e, "exit_code", 0) or 0)
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main())
