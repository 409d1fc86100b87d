"""Child process for the exit test: a session streaming to a viewer that never answers
(nothing listens on port 9); prints the status, then must exit by itself."""

from __future__ import annotations

import sys

from mrlab.session.manager import SessionManager
from mrlab.session.messages import SessionRequest

if __name__ == "__main__":  # the stream process is spawned: it re-imports this module
    m = SessionManager(sys.argv[1])
    info = m.start(SessionRequest(adapter="sim", duration_s=1.0, rerun_url="rerun+http://127.0.0.1:9/proxy"))
    print(m.wait(info.id, 30).status, flush=True)
