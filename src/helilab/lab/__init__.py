"""Virtual lab: synthetic experiments from models used as "the rig"."""
