"""``python -m moprl.cli``: the ``moprl`` command."""

import sys

from moprl.cli import main

sys.exit(main())
