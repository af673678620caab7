"""The ``lanefollow`` command line: one module ``cmd_<name>.py`` per subcommand group."""
