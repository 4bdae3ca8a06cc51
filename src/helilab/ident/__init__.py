"""helilab.ident."""
