"""``python -m invpend.cli`` runs the command line."""

import sys

from . import main

if __name__ == "__main__":  # not on an import (autosummary imports every module)
    sys.exit(main())
