"""Small helpers every layer of the package uses (the bottom layer: it imports nothing else of ``sb3_meta``)."""
