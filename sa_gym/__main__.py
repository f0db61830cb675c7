"""``python -m sa_gym ...``: the same as the ``sa-gym`` command."""

import sys

from sa_gym.cli import main

sys.exit(main())
