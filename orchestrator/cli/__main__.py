"""``python -m orchestrator.cli``: the ``agc-cosim`` command."""
import sys

from orchestrator.cli.main import main

sys.exit(main())
