"""The ``corridor`` command: one module per subcommand group, each a few lines over the library."""
