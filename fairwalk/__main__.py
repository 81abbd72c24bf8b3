import sys

from fairwalk.cli import main

sys.exit(main())
