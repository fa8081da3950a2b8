"""``python -m egohtr_rl.cli``: the ``egohtr-rl`` command."""

import sys

from egohtr_rl.cli import main

sys.exit(main())
