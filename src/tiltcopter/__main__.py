"""``python -m tiltcopter``: the command line, as the ``tiltcopter`` script; with no command,
``run`` (the paper's manoeuvre)."""

from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
