"""hoigen: human-object interaction motion from human-level instructions."""

__version__ = "0.1.0"
