"""``python -m graspd`` is the ``graspd`` command."""

import sys

from graspd.cli import main

sys.exit(main())
