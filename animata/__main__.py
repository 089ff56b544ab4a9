import sys

from animata.cli.main import main

sys.exit(main())
