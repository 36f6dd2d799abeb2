"""``python -m mimetic`` (and ``torchrun ... -m mimetic``) runs the ``mimetic`` command.

Under torchrun, a rank that has finished (files closed, process group destroyed) leaves with
``os._exit``: on a loaded machine, gloo's threads could otherwise abort the interpreter's
shutdown ("terminate called without an active exception", exit code -6) after all work was
done, failing the whole job.
"""

import os
import sys

from mimetic.cli import main

code = main()
if "TORCHELASTIC_RUN_ID" in os.environ:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
raise SystemExit(code)
