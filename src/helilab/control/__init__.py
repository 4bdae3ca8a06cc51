"""helilab.control."""
