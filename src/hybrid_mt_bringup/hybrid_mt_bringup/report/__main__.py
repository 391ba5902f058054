"""``python -m hybrid_mt_bringup.report``: the report's command line (cli.py)."""

from hybrid_mt_bringup.report.cli import main

raise SystemExit(main())
