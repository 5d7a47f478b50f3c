"""``python -m mbtrpo`` is the ``mbtrpo`` command."""

import sys

from mbtrpo.cli import main

sys.exit(main())
