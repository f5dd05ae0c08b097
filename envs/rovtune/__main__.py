"""``python -m rovtune``: the ``rovtune`` command line (:func:`rovtune.cli.main`)."""

import sys

from rovtune.cli import main

if __name__ == "__main__":
    sys.exit(main())
