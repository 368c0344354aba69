"""``python -m nsmc.cli``: the ``nsmc`` command."""

import sys

from . import main

sys.exit(main())
