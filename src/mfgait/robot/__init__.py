"""Real-trial backends (reality proxy, operator console, external command) and trial outcomes."""
