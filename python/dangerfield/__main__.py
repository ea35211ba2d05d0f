"""``python -m dangerfield``: the ``dangerfield`` command line."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
