"""Study protocols: the shipped protocol files (*.toml, a public contract) and the Python that reads them:
the format and its registry (`protocol`), its tables and `[world]` section, and the compiled schedule."""
