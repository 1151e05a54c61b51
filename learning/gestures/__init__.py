"""Seed 000's learner: REACHGRAB repaired by prospective learning into gaze and pointing gestures; its actions,
perception of the person and the objects, config and the learner."""
