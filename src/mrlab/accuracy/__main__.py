"""`python -m mrlab.accuracy`: see `mrlab.accuracy._cli`."""

import sys

from mrlab.accuracy._cli import main

sys.exit(main())
