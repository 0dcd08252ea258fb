"""``python -m pipeline`` is the same as the ``pipeline`` console script."""

import os
import sys

from pipeline.cli import main

code = main()
if code == 130:
    # Interrupted (the CLI has already cleaned up and said so). Under ``python -m`` CPython may
    # then end the process by re-raising SIGINT (status -2 instead of 130) when a KeyboardInterrupt
    # passed through a C extension's nested evaluation (seen with IPOPT solves); the console script
    # exits with 130. Exit with the documented status directly.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(130)
sys.exit(code)
