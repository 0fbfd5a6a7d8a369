"""Feedback controllers that a world engine calls at every simulation step."""
