"""``python -m softarm_fmu.studies.claims_report``."""
import sys

from . import main

sys.exit(main())
