"""``python -m promp_predictor.cli``: the ``promp-predictor`` command."""

import sys

from promp_predictor.cli.commands import main

sys.exit(main())
