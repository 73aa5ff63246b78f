"""Small helpers shared by several command-line tools."""
