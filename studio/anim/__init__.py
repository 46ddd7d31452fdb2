"""Animations and comparisons: the core runs behind them, frame builders, drawers, the player,
recording, planner comparison. See studio/README.md for one line per module."""
