"""``python -m trackjax.cli`` = the ``trackjax`` command."""

import sys

from trackjax.cli import main

sys.exit(main())
