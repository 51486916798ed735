"""``python -m orchestrator`` is the ``mdof`` command."""

from orchestrator.cli.main import main

raise SystemExit(main())
