"""``python -m quadteleop``: the same as the ``quadteleop`` command."""

from quadteleop.cli import main

raise SystemExit(main())
