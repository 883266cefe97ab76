"""``python -m sitl_sim``: the same as ``sitl-fleet``."""
from sitl_sim.cli import main

raise SystemExit(main())
