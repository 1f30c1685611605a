"""`python -m app.motion CONTROL_FD STREAM_FD`: started by `MotionProcess`, not by hand."""

import sys

from app.motion._host import main

raise SystemExit(main(sys.argv[1:]))
