"""Sweeps: plan the matrix, run it in parallel and resumably, keep every episode in the
store; the leaderboard run and the CI regression check built on them."""
