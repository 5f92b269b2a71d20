"""`python -m impedance_diffusion`: the same as the `impdiff` command."""

import sys

from impedance_diffusion.cli import main

sys.exit(main())
