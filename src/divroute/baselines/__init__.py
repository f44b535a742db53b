"""Baseline planners the paper compares with (Fig. 10), on the same dense mesh graph."""
