"""Reports from stored results: the leaderboard tables, the HTML report, plots, one
episode's files, the scene and condition reports."""
