"""Import ``mujoco.mjx`` quietly.

MJX probes for its optional Warp backend at import and *prints* the failure to stdout, which would
corrupt the JSON our commands write there. We use MJX's JAX implementation, so the probe's result
does not matter: swallow that output once, here, and import ``mjx`` from this module everywhere.
"""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401

__all__ = ["mjx"]
