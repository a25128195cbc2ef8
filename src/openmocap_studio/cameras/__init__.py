"""Camera sources: synthetic rig, replayed take folders (and real cameras)."""
