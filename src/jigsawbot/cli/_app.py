"""The typer application that every `jigsawbot` subcommand registers on (apart from
`jigsawbot.cli`, which imports the subcommand modules, so that no import cycle runs
between the package and its modules)."""

import typer

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="jigsawbot: a robot work cell that assembles jigsaw puzzles with vision and force feedback.",
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain click errors: the error is the last line on stderr, no box around it
)


@app.callback()
def _root() -> None:
    """jigsawbot: a robot work cell that assembles jigsaw puzzles with vision and force feedback."""
