"""`python -m service.docs`: see `service.docs.generate`."""

import sys

from service.docs.generate import main

sys.exit(main())
