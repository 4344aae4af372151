"""Accepted results, one file per entry, and the built leaderboard."""
