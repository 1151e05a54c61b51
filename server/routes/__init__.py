"""The HTTP routers: the sessions API, the dashboard, the front page, the study path and review."""
