"""``python -m sdtg.datasets``: see :mod:`sdtg.datasets.cli`."""
from sdtg.datasets.cli import main

raise SystemExit(main())
