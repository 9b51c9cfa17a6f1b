"""``python -m orchestration.figures``: the ``timoshenko-cosim figures`` subcommand."""

import sys

from .command import main

sys.exit(main())
