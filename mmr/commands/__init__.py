"""Subcommands of `mmr`: one module per subcommand, each with `register(subparsers)`.

`mmr.cli` discovers the modules of this package, so adding a subcommand is adding a module here; its
heavy imports belong inside the handler so that `mmr --help` stays fast.
"""
