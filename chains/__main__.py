import sys

try:
    from .cli import main
except KeyboardInterrupt:          # Ctrl-C while Python loads the command line: nothing has started
    print("interrupted", file=sys.stderr)
    sys.exit(130)

sys.exit(main())
