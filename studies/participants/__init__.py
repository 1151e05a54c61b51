"""A session's participants: the person's side (`participant`), the simulated ones by profile (`profiles`, the
registry on top), each simulated person in its own module, and the hand motions they share at the bottom."""
