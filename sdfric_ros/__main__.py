"""``python -m sdfric_ros`` is the ``sdfric`` command line."""

import sys

from sdfric_ros.cli.main import main

sys.exit(main())
