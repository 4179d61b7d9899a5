import sys

from caltennis_data.cli.main import main

sys.exit(main())
