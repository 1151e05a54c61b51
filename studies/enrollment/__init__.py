"""Enrollment: assigning participants who join through a study link to slots of the compiled schedule."""
