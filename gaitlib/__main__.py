"""``python -m gaitlib``: the ``gaitlib`` command."""

import sys

from gaitlib.cli import main

sys.exit(main())
