"""``python -m abshape.cli``."""

import sys

from abshape.cli import main

sys.exit(main())
