"""Metrics layer: A_ROW geometry, right-of-way violations, headways, episode summaries."""
