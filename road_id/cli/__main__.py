"""``python -m road_id.cli``: the ``road-id`` command line."""

import sys

from road_id.cli import main

sys.exit(main())
