"""``python -m torchrt ...``: the same command line as the ``torchrt`` script."""

from torchrt.cli import main

raise SystemExit(main())
