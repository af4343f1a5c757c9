"""``python -m reload``: the ``reload`` command line."""

from reload.cli import main

if __name__ == "__main__":
    main()
