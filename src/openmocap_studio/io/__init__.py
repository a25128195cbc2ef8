"""File formats: take folders, calibration, labels, TRC, CSV (pure Python, no Qt)."""
