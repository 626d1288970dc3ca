"""``python -m pinodual``: the same program as the ``pinodual`` command."""

from pinodual.cli import main

raise SystemExit(main())
