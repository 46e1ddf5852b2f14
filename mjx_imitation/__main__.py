"""``python -m mjx_imitation``, the same as ``mjx-imitation``."""

import sys

from mjx_imitation.cli import main

sys.exit(main())
