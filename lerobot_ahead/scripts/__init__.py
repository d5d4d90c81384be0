"""Command-line tools of the package (each a LeRobot-style draccus CLI)."""
