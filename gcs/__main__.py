"""``python -m gcs``: the ``gcs`` command line."""
import sys

from gcs.cli import main

sys.exit(main())
