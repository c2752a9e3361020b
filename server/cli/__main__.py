"""``python -m server.cli``: the same as the ``sgtm`` console script."""

import sys

from server.cli import main

sys.exit(main())
