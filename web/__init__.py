"""The studio's own browser pages: the study path and the dashboard (templates and files in web/static)."""
