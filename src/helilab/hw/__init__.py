"""helilab.hw."""
