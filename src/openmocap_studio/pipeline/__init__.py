"""The algorithms: POI detection, tracking, reconstruction, calibration (pure numpy/cv2/scipy)."""
