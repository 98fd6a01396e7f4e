import sys

from mixgail.cli import main

sys.exit(main())
