import sys

from spraypath.studio.cli import main

if __name__ == "__main__":  # a spawned/forkserver child re-imports the main module: do not run the CLI there
    sys.exit(main())
