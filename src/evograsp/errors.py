"""User-facing errors: the CLI prints their message on one line and exits with status 2.

One rule for which to raise:

* :class:`InputError` — a value or file the user gave is invalid (an option out of range, an
  unreadable mesh, a foreign checkpoint, a run folder holding other settings). Every check of user
  input raises this, in the library as in the commands, so a library caller and the command line
  see the same message.
* :class:`EvograspError` — the user can fix it but it is not their input: the installation or the
  environment (a missing optional package, a shipped file missing).
* ``ValueError`` and the like are programming errors only: a value no user input can produce
  (inputs are checked where they enter, :class:`~evograsp.evolution.config.EvolveConfig` for instance).
  They end in a traceback on purpose.
"""


class EvograspError(Exception):
    """An error the user can fix; the base of every error the CLI reports on one line."""


class InputError(EvograspError):
    """A file or value given by the user is invalid."""
