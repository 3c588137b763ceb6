"""`python -m orchestrator.cli ...` is `ocl-cosim ...`."""

import sys

from . import main

sys.exit(main())
