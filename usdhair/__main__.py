"""``python -m usdhair`` runs the command line."""

from .cli import entry

entry()
