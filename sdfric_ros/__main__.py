"""``python -m sdfric_ros`` is the ``sdfric`` command line."""

import sys

from sdfric_ros.cli import main

sys.exit(main())
