"""``python -m semkg`` runs the ``semkg`` command."""

import sys

from semkg.cli import main

sys.exit(main())
