"""Questionnaires of a protocol: item kinds and their answer checks (`items`), the ready blocks (`blocks`)."""
