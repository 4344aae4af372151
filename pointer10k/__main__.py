"""`python -m pointer10k SUBCOMMAND`."""

from .cli import main

raise SystemExit(main())
