"""The remus100-fins study: rudder feasibility, tuning grid, mission variants (cosim.studies.remus_fins).

    python scripts/remus_fins_study.py [--out DIR] [--workers 2] [--stop-time T] [--skip-grid]
"""

import sys

from cosim.studies.remus_fins import main

if __name__ == "__main__":
    sys.exit(main())
