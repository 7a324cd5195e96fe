"""``python -m squeal_model`` runs the ``squeal`` command line."""

from __future__ import annotations

import sys

from .cli import main

sys.exit(main())
