"""pytest setup: import meshpipe from a build tree when MESHPIPE_PYTHONPATH is set
(e.g. MESHPIPE_PYTHONPATH=build/python), else use the installed package."""

import os
import sys

_path = os.environ.get("MESHPIPE_PYTHONPATH")
if _path:
    sys.path.insert(0, os.path.abspath(_path))
