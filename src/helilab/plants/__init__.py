"""helilab.plants."""
