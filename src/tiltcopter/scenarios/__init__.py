"""Example scenario files (``tiltcopter run <file>``, ``tiltcopter sweep <file>``)."""
