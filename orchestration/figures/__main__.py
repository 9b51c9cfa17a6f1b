"""``python -m orchestration.figures``: the ``timoshenko-cosim figures`` subcommand."""

import sys

from ..cli.figures import main

sys.exit(main())
