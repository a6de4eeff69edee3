"""``python -m pmill_rs``: the ``pmill`` command line."""

from .cli import main

raise SystemExit(main())
