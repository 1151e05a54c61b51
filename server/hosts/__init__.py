"""Session hosts: each live session in its own OS process, driven by the app through typed messages."""
