import sys

from flair_lib.artifact.cli import main

sys.exit(main())
