"""python -m harness.hardcases: the hard-case table (see harness.hardcases.runner.main)."""
import sys

from harness.hardcases.runner import main

sys.exit(main())
