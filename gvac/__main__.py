"""``python -m gvac``: the command line (the same as the ``gvac`` script)."""
import sys

from gvac.apps.cli import main

sys.exit(main())
