"""``python -m moprl``: the ``moprl`` command (the same as ``python -m moprl.cli``)."""

import sys

from moprl.cli import main

sys.exit(main())
