import sys

from stapp_sb3.cli import main

sys.exit(main())
