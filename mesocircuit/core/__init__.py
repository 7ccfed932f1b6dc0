"""Core: errors, limits, workers, progress and formatting; imports nothing else of the package."""
