"""Built-in topologies (YAML files beside this module), addressable by name."""
