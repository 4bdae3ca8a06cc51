"""Closed loops assembled from plants, sensors, estimators and controllers."""
