"""Training and evaluation of policies on the XV-15 environments (the ``rl`` extra trains)."""
