"""Training-data synthesis: ground truth per real case, the coordinate-map network's crops, the
locator's whole-frame samples, appearance randomisation and occluders."""
