"""Labelling with no clicks: anonymous 3D points, 3D tracks, marker sets, rigid bodies."""
