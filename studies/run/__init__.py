"""Running a session, headless or live: the one `Session` loop, its clock, log, checkpoints and judges, the
learner registry, what a run writes (rows, seeding, records), crash recovery and re-simulation."""
