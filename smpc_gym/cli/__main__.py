"""``python -m smpc_gym.cli``: the ``smpc-gym`` command."""

import sys

from . import main

sys.exit(main())
