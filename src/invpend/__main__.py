"""``python -m invpend`` runs the command line."""

import sys

from .cli import main

if __name__ == "__main__":  # not on an import (autosummary imports every module)
    sys.exit(main())
