"""``python -m dhdyn``: the same program as the ``dhdyn`` command."""

import sys

from dhdyn.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
