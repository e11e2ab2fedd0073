"""``python -m console`` is the same program as the ``armconsole`` script."""

import sys

from console.cli import main

sys.exit(main())
