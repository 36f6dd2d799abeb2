"""``python -m mimetic`` (and ``torchrun ... -m mimetic``) runs the ``mimetic`` command."""

from mimetic.cli import main

raise SystemExit(main())
