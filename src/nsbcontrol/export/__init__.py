"""Exports of a run folder for the tools of the field: MCAP (ROS 2, Foxglove) and CSV."""
