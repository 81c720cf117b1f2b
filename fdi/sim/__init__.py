"""The closed-loop simulator: planning, the batched 1 kHz loop, and run records."""
