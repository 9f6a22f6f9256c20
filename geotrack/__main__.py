"""``python -m geotrack``: the command line (:mod:`geotrack.cli`)."""

from geotrack.cli import main

raise SystemExit(main())
