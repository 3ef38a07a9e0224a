"""``python -m pipeline.convert`` (see ``--help``)."""

from pipeline.convert.cli import main

main()
