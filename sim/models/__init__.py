"""The project's own MJCF for Dexter, the Katana 6M180 and the props of the scenes."""
