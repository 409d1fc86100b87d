"""The `mrlab` command line: one module per command group, each with `register(sub)`."""
