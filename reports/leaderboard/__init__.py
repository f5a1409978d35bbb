"""The real-data leaderboard: every method on the common support, ranks and profiles; the Hopkins 155 table."""
