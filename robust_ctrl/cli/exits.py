"""The command line's exit statuses, one table for every command."""

#: A command that did what it was asked.
EXIT_OK = 0
#: An error that is a bug (its traceback shown).
EXIT_BUG = 1
#: A campaign every run of which failed with an error (the command worked).
EXIT_FAILED = 1
#: A refused command line or configuration (argparse's).
EXIT_USAGE = 2
#: A campaign or search whose executor lost runs (``--resume`` runs them).
EXIT_INCOMPLETE = 3
#: ``track --fail-on-spec`` when a run fails the spec.
EXIT_SPEC_FAILED = 4
#: After Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: When stdout's reader has gone (``| head``): 128 + SIGPIPE, as a program
#: the signal stopped.
EXIT_BROKEN_PIPE = 141
