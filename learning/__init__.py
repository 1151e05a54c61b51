"""learning: pure learners and controllers. Observations in, commands out; no MuJoCo, viser or FastAPI.

Randomness comes from an injected numpy Generator; nothing here reads the clock or writes to disk.
"""
