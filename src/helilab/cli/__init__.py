"""The ``helilab`` command line: one typer app, sub-apps per activity.

Each capability keeps its commands in its own ``helilab.cli._*`` module, which attaches them
to the apps defined here. Library errors (:class:`helilab.errors.HelilabError`) become a
one-line message on stderr and exit code 2.
"""

from __future__ import annotations

import importlib
import sys

import typer
from rich.console import Console

from helilab.errors import HelilabError

app = typer.Typer(help="helilab: laboratory and small unmanned helicopters in Python.",
                  no_args_is_help=True, pretty_exceptions_enable=False, add_completion=False)
identify_app = typer.Typer(help="Identify model parameters from data.", no_args_is_help=True)
lab_app = typer.Typer(help="Virtual lab: synthetic experiments from a model.", no_args_is_help=True)
generate_app = typer.Typer(help="Generate a synthetic dataset.", no_args_is_help=True)
app.add_typer(identify_app, name="identify")
app.add_typer(lab_app, name="lab")
lab_app.add_typer(generate_app, name="generate")

err_console = Console(stderr=True, soft_wrap=True)  # messages stay greppable, unwrapped

# Command modules; each one owns its commands.
_COMMAND_MODULES = (
    "helilab.cli._run",
    "helilab.cli._quanser3dof",
    "helilab.cli._batch",
    "helilab.cli._hover",
    "helilab.cli._twodof",
    "helilab.cli._acquire",
)


def _load_commands() -> None:
    for mod in _COMMAND_MODULES:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


def fail(message: str) -> typer.Exit:
    """Print an error line and return the exit-2 exception to raise."""
    err_console.print(f"[bold red]error:[/] {message}", highlight=False)
    return typer.Exit(code=2)


def main() -> None:
    """Console-script entry point."""
    _load_commands()
    try:
        app()
    except HelilabError as exc:
        err_console.print(f"[bold red]error:[/] {exc}", highlight=False)
        sys.exit(2)
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)


_load_commands()
