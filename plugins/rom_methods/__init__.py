"""Built-in aurora-flow plugins, registered through the `aurora_flow` entry-point group."""
