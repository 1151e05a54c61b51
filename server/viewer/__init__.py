"""The participant's viewer: a World mirrored into viser (`scene_viewer`), its geoms batched, drags on the
table's plane, and the token-checked websocket relay that reaches it."""
