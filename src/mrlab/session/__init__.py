"""Live sessions: the control loop, modes, safety, recording and the session service."""
