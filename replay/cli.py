"""The ``handover`` console script.

Subcommands of ``replay`` are built in; those of ``perception`` and ``sim``
are found through the ``handover.commands`` entry-point group and loaded only
when asked for by name, so ``handover rescore`` never imports the simulator
or torch. An entry point names a :class:`Command` object in a light module
(heavy imports happen inside ``run``).

>>> Command("hello", "say hello", lambda p: None, lambda a: 0).name
'hello'
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable, Sequence
from importlib.metadata import entry_points

from replay.errors import InputError
from replay.files import missing_folders, remove_if_empty

ENTRY_POINT_GROUP = "handover.commands"
DISTRIBUTION = "handover-replay"

# Top-level package of a command's module -> the extra that installs what it needs.
EXTRA_OF_PACKAGE = {"sim": "sim", "perception": "perception", "pipeline": "all"}
OUR_PACKAGES = ("replay", "sim", "perception", "pipeline")
# Modules only one extra installs (others, e.g. cv2 or scipy, follow the command's package).
EXTRA_OF_MODULE = {"torch": "perception", "pybullet": "sim", "pybullet_data": "sim",
                   "trimesh": "sim", "coacd": "sim", "manifold3d": "sim", "filterpy": "dev"}

# name -> "module:attribute" of the replay commands (no heavy imports at load).
BUILTIN_COMMANDS: dict[str, str] = {
    "rescore": "replay.commands.rescore:COMMAND",
    "diagnose": "replay.commands.diagnose:COMMAND",
    "compare": "replay.commands.compare:COMMAND",
    "view": "replay.commands.view:COMMAND",
    "inspect": "replay.commands.inspect:COMMAND",
    "report": "replay.commands.report:COMMAND",
}


OUTPUT_FOLDER_DESTS = ("out", "out_log", "explain", "cache_dir", "work_dir", "overlay")
"""The options that name where a command writes: the folders one of them names that did not
exist before a command that then fails (exit status ≠ 0) are removed again if still empty."""


@dataclasses.dataclass(frozen=True)
class Command:
    """One subcommand: its name, one-line help, argument set-up and runner.

    ``run`` returns the exit status; it raises :class:`InputError` for bad
    input, which the dispatcher prints as one line with exit status 2.
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless the help already says it."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if text == argparse.SUPPRESS:
            return text
        if ("default" in text or action.default in (None, False, argparse.SUPPRESS)
                or not action.option_strings):
            return text
        return f"{text} (default: %(default)s)".lstrip()


def _available() -> dict[str, str]:
    found = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found[ep.name] = ep.value
    for name, target in BUILTIN_COMMANDS.items():
        module = target.split(":")[0]
        if importlib.util.find_spec(module) is not None:
            found[name] = target
    return dict(sorted(found.items()))


def _load(target: str) -> Command:
    module_name, _, attr = target.partition(":")
    command = getattr(importlib.import_module(module_name), attr)
    if not isinstance(command, Command):
        raise TypeError(f"{target} is not a replay.cli.Command")
    return command


def _describe(target: str) -> str:
    """The one-line help of a command (its light module is imported; no heavy import)."""
    try:
        return _load(target).help.splitlines()[0]
    except Exception:  # noqa: BLE001 - a broken plug-in must not break --help
        return "(unavailable: its package does not import)"


def _usage(commands: dict[str, str]) -> str:
    width = max([len(n) for n in commands] + [8])
    names = "\n".join(f"  {name:<{width}}  {_describe(t)}" for name, t in commands.items())
    return (
        "usage: handover COMMAND [ARGS...]\n\n"
        "Replay, re-score and debug human-to-robot handovers.\n\n"
        f"commands:\n{names}\n\n"
        "Run 'handover COMMAND --help' for the arguments of one command."
    )


def missing_extra(name: str, target: str, exc: ModuleNotFoundError) -> str | None:
    """One line saying which extra the command ``name`` (at ``target``) needs, when ``exc``
    is a third-party module missing from the install; None otherwise."""
    missing = (exc.name or "").split(".")[0]
    if not missing or missing in OUR_PACKAGES:
        return None
    package = target.split(".")[0]
    extra = EXTRA_OF_PACKAGE.get(package, "all")
    if extra != "all":  # a sim or perception verb may reach the other layer's module
        extra = EXTRA_OF_MODULE.get(missing, extra)
    return (f"handover {name} needs the [{extra}] extra ({missing} is not installed): "
            f"pip install '{DISTRIBUTION}[{extra}]'")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``handover`` script; returns the exit status.

    A reader that closed stdout early (``handover inspect LOG | head -3``) ends the command
    quietly with status 1, no traceback: stdout is pointed at ``os.devnull`` so the flush
    at exit cannot fail again (the recipe of the Python docs, "Note on SIGPIPE").
    """
    try:
        status = _dispatch(list(sys.argv[1:] if argv is None else argv))
        sys.stdout.flush()  # a closed pipe shows here, not in the interpreter's exit
    except BrokenPipeError:
        _stdout_to_devnull()
        return 1
    return status


def _stdout_to_devnull() -> None:
    """Point the stdout file descriptor at ``os.devnull`` (nothing when it has none)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # replaced by a test's capture
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


def _dispatch(args: list[str]) -> int:
    """Run the command ``args[0]`` with the arguments ``args[1:]``; the exit status."""
    commands = _available()
    if not args or args[0] in ("-h", "--help"):
        print(_usage(commands))
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in commands:
        print(f"handover: error: unknown command {name!r} (try: {', '.join(commands)})",
              file=sys.stderr)
        return 2
    try:
        command = _load(commands[name])
        parser = argparse.ArgumentParser(prog=f"handover {name}", description=command.help,
                                         formatter_class=DefaultsHelpFormatter)
        command.add_arguments(parser)
        namespace = parser.parse_args(rest)
        made = [q for dest in OUTPUT_FOLDER_DESTS
                if isinstance(getattr(namespace, dest, None), str | os.PathLike)
                for q in missing_folders(getattr(namespace, dest))]  # fmt: skip
        status = 1
        try:
            status = int(command.run(namespace))
        finally:
            if status != 0:  # refused or failed: the folders it made and left empty go
                remove_if_empty(made)
        return status
    except ModuleNotFoundError as exc:
        line = missing_extra(name, commands[name], exc)
        if line is None:
            raise
        print(line, file=sys.stderr)
        return 2
    except InputError as exc:
        print(f"handover {name}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"handover {name}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
