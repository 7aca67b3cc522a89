import sys

from jaxsph.drivers.cli import main

sys.exit(main())
