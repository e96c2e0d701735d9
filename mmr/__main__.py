import sys

from mmr.cli import main

sys.exit(main())
