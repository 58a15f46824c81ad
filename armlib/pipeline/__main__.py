"""``python -m armlib.pipeline``: the command line of the report pipeline."""

import sys

from armlib.pipeline.driver import main

sys.exit(main())
