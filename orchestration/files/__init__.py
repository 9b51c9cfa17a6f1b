"""Files written whole, the lock of an output folder, and archives opened within limits."""
