"""``python -m agent.cli``: the ``pamcts`` command."""

import sys

from agent.cli import main

sys.exit(main())
