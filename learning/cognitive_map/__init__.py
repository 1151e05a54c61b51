"""Seed 002's learner: focal vision, the cognitive map (`graph`) and motor control, and the learner on them."""
