"""``python -m gcs``: the ``gcs`` command line."""
import sys

from gcs.cli.main import main

sys.exit(main())
