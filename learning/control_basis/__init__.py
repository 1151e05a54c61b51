"""Seed 001's learner on the control basis: controllers and their composition (`controllers`), the schemas as
actions (`schemas`), the arm's REACH details, Dexter's perception (images, body mask, background views) and
the learner with its config."""
