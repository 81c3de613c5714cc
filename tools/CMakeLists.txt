# The `autoshaper` command: one executable, one source file per subcommand.
