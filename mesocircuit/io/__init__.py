"""File readers and writers: plant files, graph files, bounded reads, atomic outputs."""
