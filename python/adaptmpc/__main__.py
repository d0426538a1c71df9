import sys

from adaptmpc.cli import main

sys.exit(main())
