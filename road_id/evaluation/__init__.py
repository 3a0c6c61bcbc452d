"""Scoring identified profiles against a ground truth: the only stage that sees a truth."""
