"""Review of a recorded session in viser: its viewer, panels and registry, the HTML export and `dyad review`."""
