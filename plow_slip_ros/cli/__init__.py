"""The ``plow-slip`` command line: parsing, the table of commands, one error handler."""
