"""helilab.data."""
