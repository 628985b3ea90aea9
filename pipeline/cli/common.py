"""What every ``ttm-pipe`` command shares: the app, its errors, its common options.

The app's command group turns a command line that does not parse into one error line;
:func:`_handle_errors` turns a :class:`~pipeline.errors.PipelineError` into one
``error: ...`` line and its exit status; the options several commands take are declared
here once. Like every module of the CLI, this one imports only typer, the standard
library and :mod:`pipeline.defaults` (``tests/test_startup.py``).
"""

import contextlib
import functools
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ParamSpec, TypeVar

import typer
from typer.core import TyperGroup

from pipeline._version import __version__
from pipeline.defaults import Fitter, Method
from pipeline.errors import InputError, PipelineError, UsageError

if TYPE_CHECKING:
    from typer._click.core import Context
    from typer._click.exceptions import UsageError as ClickUsageError

else:
    # click's UsageError, the base of every error in parsing a command line: typer >= 0.26
    # raises those of its own copy of click, older typer click's; BadParameter is one
    # of them either way.
    ClickUsageError = typer.BadParameter.__base__

__all__ = ["app"]

DEBUG = "--debug"


class _Group(TyperGroup):
    """The app's command group: a command line that does not parse is one error line.

    typer would print click's usage error as a boxed panel of several lines; here it
    is one ``error: ...`` line and exit status 2, as every other error. ``--debug`` is
    the group's option, also taken after the command (``ttm-pipe fit ... --debug``).
    """

    def make_context(
        self,
        info_name: str | None,
        args: list[str],
        parent: "Context | None" = None,
        **extra: Any,  # noqa: ANN401 - click's own signature
    ) -> "Context":
        """Parse the command line, ``--debug`` moved to the front; errors as one line."""
        with _one_line_usage_errors():
            return super().make_context(info_name, _debug_first(args), parent, **extra)

    def invoke(self, ctx: "Context") -> Any:  # noqa: ANN401 - click's own signature
        """Run the command; the errors in parsing its own options as one line."""
        with _one_line_usage_errors():
            return super().invoke(ctx)


def _debug_first(args: list[str]) -> list[str]:
    """``args`` with ``--debug`` (before any ``--``) moved to the front, where the group takes it.

    A value of an option that reads ``--debug`` (``--title --debug``) would be taken
    for the flag too: no option of ttm-pipe has a use for such a value.
    """
    end = args.index("--") if "--" in args else len(args)
    if DEBUG not in args[:end]:
        return args
    return [DEBUG, *(a for a in args[:end] if a != DEBUG), *args[end:]]


@contextlib.contextmanager
def _one_line_usage_errors() -> Iterator[None]:
    """Print a usage error of click as one ``error:`` line with a hint; exit 2."""
    try:
        yield
    except ClickUsageError as err:
        if type(err).__name__ == "NoArgsIsHelpError":  # the help is already printed
            raise
        message = _as_ours(err.format_message())
        if err.ctx is not None:
            message += f" (see {err.ctx.command_path} --help)"
        _print_error(message)
        raise typer.Exit(err.exit_code) from None


def _as_ours(text: str) -> str:
    """A message of click as ours read: no capital after ``error:`` or the first colon.

    >>> _as_ours("Invalid value for '--tau': 'abc' is not a valid float.")
    "invalid value for '--tau': 'abc' is not a valid float"
    """
    head, sep, tail = text.strip().rstrip(".").partition(": ")
    return _lower_first(head) + sep + _lower_first(tail)


def _lower_first(text: str) -> str:
    """``"Missing option"`` -> ``"missing option"``; ``"MCAP ..."`` stays as it is."""
    if text[:1].isupper() and text[1:2].islower():
        return text[0].lower() + text[1:]
    return text


app = typer.Typer(
    name="ttm-pipe",
    cls=_Group,
    help="Learn temporal task models from recorded bimanual demonstrations.",
    rich_markup_mode="rich",
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
)

INTERRUPTED = 130
"""Exit status of a run stopped by Ctrl-C (128 + SIGINT, as shells report it)."""

# Options several commands take, declared once: the same flag, help and type wherever
# it appears. Those whose help names what the command runs are made by a function.
Ignore = Annotated[
    str, typer.Option(help="Labels to leave out, comma-separated (verbs or action ids).")
]
Epsilon = Annotated[float, typer.Option(help="Equality margin, seconds.")]
Tau = Annotated[float, typer.Option(help="Least degree of a candidate STTC.")]
MinStd = Annotated[float, typer.Option(help="Variance floor of the GMMs as a std, seconds.")]
GmmSeed = Annotated[int, typer.Option(help="Seed of the GMM initialisation.")]
MethodOption = Annotated[
    Method, typer.Option(help="apkm: fuzzy relations; symbolic: the crisp baseline.")
]
Methods = Annotated[str, typer.Option(help="Methods, comma-separated.")]
FitterOption = Annotated[
    Fitter,
    typer.Option(help="batched: numpy EM over all sets at once; sklearn: the reference."),
]
KeypointsArgument = Annotated[Path, typer.Argument(help="Keypoint table.", show_default=False)]
ConstraintsArgument = Annotated[
    Path, typer.Argument(help="Constraints file (constraints.json).", show_default=False)
]
Topic = Annotated[str, typer.Option(help="Annotation topic in ROS and MCAP recordings.")]
Fps = Annotated[float, typer.Option(help="Frame rate of KIT Bimanual Actions label files.")]


def _items(text: str) -> tuple[str, ...]:
    """The items of a comma-separated option (``--ignore``, ``--methods``), blanks left out."""
    return tuple(x.strip() for x in text.split(",") if x.strip())


def _output(help_text: str) -> Any:  # noqa: ANN401 - typer's OptionInfo
    """``--output``/``-o``: what the command writes."""
    return typer.Option("--output", "-o", help=help_text)


def _jobs(help_text: str, default: str) -> Any:  # noqa: ANN401 - typer's OptionInfo
    """``--jobs``/``-j``: worker processes; ``help_text`` says what each runs."""
    return typer.Option("--jobs", "-j", help=help_text, show_default=default)


def _scheduler(what: str) -> Any:  # noqa: ANN401 - typer's OptionInfo
    """``--scheduler``: run ``what`` on a Dask cluster instead of local processes."""
    return typer.Option(
        help=f"{what} on the Dask cluster of this scheduler, tcp://host:port "
        r"(needs ttm-pipe\[cluster]).",  # \[: not rich markup
        show_default=False,
    )


def _occurrences(
    help_text: str = "Learn repeated actions as their occurrences, as fit --occurrences does.",
) -> Any:  # noqa: ANN401 - typer's OptionInfo
    """``--occurrences``: learn an action repeated within a demonstration per occurrence."""
    return typer.Option("--occurrences", help=help_text)


P = ParamSpec("P")
R = TypeVar("R")


class _State:
    debug = False


def _handle_errors(command: Callable[P, R]) -> Callable[P, R]:
    """Report a PipelineError as one line (its traceback with --debug) and its exit status."""

    @functools.wraps(command)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return command(*args, **kwargs)
        except PipelineError as err:
            if _State.debug:
                from pipeline.stages.progress import stderr

                stderr.print_exception()
            else:
                # A stage names a parameter as the Python API does; here it is a flag.
                _print_error(err.flagged() if isinstance(err, UsageError) else str(err))
            raise typer.Exit(err.exit_code) from None

    return wrapper


def _print_error(text: str) -> None:
    """Print ``error: <text>`` on stderr as one line (``error:`` in red on a terminal).

    click's echo, not rich: printing one line must not cost rich's import.
    """
    typer.secho("error:", fg="red", bold=True, err=True, nl=False)
    typer.echo(f" {_one_line(text)}", err=True)


def _one_line(text: str) -> str:
    """Join the lines of a message: a library's reason (a YAML error) may span several."""
    return " ".join(line.strip() for line in text.splitlines() if line.strip())


def _say(text: str) -> None:
    """Print one status line on stderr, unwrapped, as it is."""
    typer.echo(text, err=True)


def _exist(*paths: Path, folders: bool = False) -> None:
    """Refuse a missing input before its stage is imported: a typo costs no start-up.

    The stage checks again (a Python caller passes through no command line); the
    message is the same.
    """
    for path in paths:
        if not path.exists():
            raise InputError(path, "no such file or directory" if folders else "no such file")


def _count(n: int, noun: str) -> str:
    """Return ``"1 record"`` or ``"3 records"``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _version(value: bool) -> None:
    if value:
        typer.echo(f"ttm-pipe {__version__}")
        raise typer.Exit


@app.callback()
def _main(
    debug: Annotated[
        bool,
        typer.Option(DEBUG, help="Show the traceback of an error (also after the command)."),
    ] = False,
    version: Annotated[  # noqa: ARG001 - handled by its callback
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Show the version."),
    ] = False,
) -> None:
    """Learn temporal task models from recorded bimanual demonstrations."""
    _State.debug = debug
