"""The `etswarm` command line: the top floor, a thin shell over the library (docs/design.md)."""
