import sys

from adaptmpc.experiments.cli import main

sys.exit(main())
