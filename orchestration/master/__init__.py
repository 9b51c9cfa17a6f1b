"""One run: the master algorithms, the executors of the steps (Python and the compiled loop),
recording, the envelope, the limits and interrupts, the time grid."""
