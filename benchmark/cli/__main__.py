"""``python -m acord_bench.cli``: the same as the ``acord-bench`` command."""

import sys

from acord_bench.cli import main

sys.exit(main())
