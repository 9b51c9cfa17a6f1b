"""The command line: the parser, its subcommands and their options."""
