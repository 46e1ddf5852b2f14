"""``python -m mjx_imitation``, the same as ``mjx-imitation``."""

import sys

try:
    from mjx_imitation.cli import main
except KeyboardInterrupt:  # Ctrl-C while the command line loads: the same line as later on
    print("interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
