"""The ``rocsafe-dbn`` command line: one module per subcommand, each exposing ``register``."""
