"""``python -m smpc_gym``: the ``smpc-gym`` command line."""

import sys

from .cli import main

sys.exit(main())
