"""`python -m shearer_cli`: the `shearer` command."""

from shearer_cli.main import app

app()
