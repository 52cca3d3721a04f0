"""``python -m satfault_drake.cli``: the ``satfault`` command."""

import sys

from satfault_drake.cli import main

sys.exit(main())
