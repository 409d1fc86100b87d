"""atheris harness: MCAP: check, recover, rewrite (ROS 2 bags: decode and map).

    .venv/bin/python fuzz/fuzz_mcap.py -runs=100000 -artifact_prefix=/tmp/ CORPUS_DIR

Only mrlab's own errors (4xx) are expected; any other exception is a crash.
tests/test_fuzz_atheris.py runs it briefly on a seed corpus built from valid inputs.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import _targets

if __name__ == "__main__":
    _targets.run(_targets.mcap, include=["mrlab.store.mcap", "mcap", "mrlab.ingest.ros2", "mcap_ros2"],
                 imports=["mrlab.store.mcap.recover", "mrlab.store.mcap.copy", "mrlab.ingest.ros2", "mcap_ros2.decoder"])
