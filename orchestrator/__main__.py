"""``python -m orchestrator`` is the ``mdof`` command."""

from .cli import main

raise SystemExit(main())
