"""Live sessions: the session thread (`session.LiveSession`, a study's `study_session`), its input queue and
paced clock, and the app's registry of them."""
